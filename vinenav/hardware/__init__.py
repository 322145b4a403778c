"""The robot: its description (body, limits, camera mounts), the Husky's serial protocol and an
emulator of the Husky's MCU for tests and bench work without the robot."""
