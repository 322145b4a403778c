"""``vinenav live`` seen by an independent Foxglove client, written here against the published
``foxglove.websocket.v1`` protocol (not the SDK's): during a simulated trial in real time it
subscribes to the camera, path, map and state channels and gets them at the configured rates;
it publishes an e-stop, and the simulated base stops."""

from __future__ import annotations

import asyncio
import json
import struct
import time

import pytest
from conftest import free_port

from schemas import CMD_VEL, NAV_STATE, PATH, RGBD_TOPIC, SIM_TRUTH, CmdVel, DetectedPath, NavState
from vinenav.runtime import MemoryBus

pytestmark = pytest.mark.integration

# the protocol as published (foxglove/ws-protocol); the SDK's server names its revision of it
# foxglove.sdk.v1 (the same operations and binary layout) and accepts only that name
PROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class FoxgloveClient:
    """The protocol's client side: serverInfo, advertise, subscribe, binary message data, and a
    client channel to publish on."""

    def __init__(self, ws):
        self.ws, self.info, self.channels = ws, None, {}
        self.got: dict[str, list[tuple[float, int]]] = {}  # topic -> (arrival, payload bytes)
        self.subs: dict[int, str] = {}

    async def read(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                m = await asyncio.wait_for(self.ws.recv(), left)
            except TimeoutError:
                return
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "serverInfo":
                    self.info = d
                elif d["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in d["channels"]})
            elif m[0] == 0x01:  # message data: subscription id, receive time, payload
                sub_id, _ = struct.unpack_from("<IQ", m, 1)
                self.got.setdefault(self.subs[sub_id], []).append((time.monotonic(), len(m) - 13))

    async def subscribe(self, topics) -> None:
        subs = []
        for i, t in enumerate(topics):
            self.subs[i] = t
            subs.append({"id": i, "channelId": self.channels[t]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def publish(self, topic: str, payload: dict, channel_id: int = 7) -> None:
        await self.ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": channel_id, "topic": topic, "encoding": "json", "schemaName": "vinenav.live"}]}))
        await asyncio.sleep(0.2)
        await self.ws.send(b"\x01" + struct.pack("<I", channel_id) + json.dumps(payload).encode())


def test_a_foxglove_client_watches_a_trial_and_its_estop_stops_the_robot(tmp_path):
    import websockets

    from vinenav.sim.loop import run_sim
    from vinenav.recording.live import LiveRates, serve_live
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    field = tmp_path / "field.geojson"
    port = free_port()

    async def main():
        sim = Simulator(load_spec("rn"), SimOptions(width=160, height=120))
        field.write_text(json.dumps(sim.field.field_map()))
        bus = MemoryBus()
        robot = bus.peer()
        cmd, state, path = robot.publisher(CMD_VEL), robot.publisher(NAV_STATE), robot.publisher(PATH, cam="front")
        frames = robot.subscribe(RGBD_TOPIC, cam="front")
        marks = {}

        async def planner_and_perception():  # drives at 0.6 m/s, a path for every front frame
            while True:
                for f in frames.drain():
                    path.publish(DetectedPath(stamp_ns=f.stamp_ns, camera="front", ref_stamp_ns=f.stamp_ns, found=True,
                                              confidence=0.9, u_px=[80.0, 80.0], v_px=[119.0, 70.0], score=[0.9, 0.8]))
                cmd.publish(CmdVel(linear_mps=0.6))
                state.publish(NavState(lane_id="L1", active_cameras=["front"], reason="tracking"))
                await asyncio.sleep(1 / 15)

        async def client():
            await asyncio.sleep(1.0)
            async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=PROTOCOLS) as ws:
                marks["protocol"] = ws.subprotocol
                fc = FoxgloveClient(ws)
                await fc.read(1.5)
                await fc.subscribe(["/cams/front/rgb", "/cams/front/path", "/field", "/nav/state", "/health"])
                t0 = time.monotonic()
                await fc.read(5.0)
                marks["watched_s"] = time.monotonic() - t0
                marks["stop"] = sim.now_ns / 1e9
                await fc.publish("/estop", {"engaged": True, "reason": "test", "source": "foxglove"})
                await fc.read(2.0)
                return fc

        tasks = [asyncio.ensure_future(planner_and_perception()),
                 asyncio.ensure_future(run_sim(bus, sim, "realtime", duration_s=11.0))]
        live = asyncio.ensure_future(serve_live(bus, "127.0.0.1", port, LiveRates(camera_hz=2.0), str(field),
                                                allowed=True, duration_s=11.0, say=lambda m: None))
        try:
            fc = await client()
            sent = await live
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            sim.close()
        return fc, sent, bus, marks

    fc, sent, bus, marks = asyncio.run(main())
    assert fc.info is not None and "clientPublish" in fc.info["capabilities"]
    n = {t: len(v) for t, v in fc.got.items()}
    secs = marks["watched_s"]
    assert 1.5 * secs <= n.get("/cams/front/rgb", 0) <= 2.5 * secs + 2, n  # 2 Hz
    assert n.get("/cams/front/path", 0) >= 1.5 * secs - 2, n  # drawn on (nearly) every frame sent
    assert n.get("/field", 0) >= 1 and n.get("/nav/state", 0) >= 1 and n.get("/health", 0) >= 0.8 * secs - 1, n
    jpeg = sum(b for _, b in fc.got["/cams/front/rgb"]) * 8 / secs / 1e6
    assert jpeg < 0.5, jpeg  # one camera of the 2 Mbit/s budget
    assert sent["received"] == {"/estop": 1}
    truth = [(m.stamp_ns / 1e9, m.linear_mps) for m in bus.messages(SIM_TRUTH)]
    before = [v for t, v in truth if marks["stop"] - 1.0 < t < marks["stop"]]
    after = [v for t, v in truth if t > marks["stop"] + 1.2]
    assert min(before) > 0.4 and after and max(after) < 0.01  # the Foxglove client's stop held the base
