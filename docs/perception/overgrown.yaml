# An overgrown block on a hazy evening, beyond what the packaged weights were trained on: lanes
# narrower than any trained (2.4 m), tall grass and weeds, a full canopy with gaps of dead
# vines, no ruts, the sun low straight ahead on every other lane, a dark, noisy, blurred and
# compressed camera. The example of `vinenav adapt` (docs/perception.md, "Adapting to a new field").
random: 4242
name: overgrown
vine_lines: 5
lane_width_m: 2.4
line_length_m: 60
lane_heading_deg: 0.0
vine_age: mature
canopy: leafy
canopy_density: 1.0
dead_vine_rate: 0.3
weed_density_per_m2: 1.5
grass_height_m: 0.4
ruts_depth_m: 0.0
sun: {azimuth_deg: 0.0, elevation_deg: 6.0, strength: 0.9}
look: {textures: true, shadows: false, background: true, objects: 8, fog_m: 50.0}
camera_effects: {exposure_ev: -0.9, auto_exposure_s: 0.0, white_balance: [1.25, 1.0, 0.75], noise_std: 12.0,
                 motion_blur_ms: 25.0, vignetting: 0.55, jpeg_quality: 25}
