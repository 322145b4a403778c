import asyncio
import logging
import threading

import msgpack
import pytest
from _examples import small_rgbd
from conftest import ROOT

from schemas import (
    CLOCK,
    CMD_VEL,
    ESTOP,
    PATH,
    RGBD_TOPIC,
    CmdVel,
    DetectedPath,
    EStop,
    SimClock,
    encode,
)
from vinenav.runtime import Inbox, MemoryBus, SteppedClock, serve


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 10))


def test_inbox_drop_oldest_and_keep_newest():
    async def main():
        loop = asyncio.get_running_loop()
        fifo = Inbox(loop, depth=3)
        for i in range(5):
            fifo.push(i)
        assert [await fifo.get() for _ in range(3)] == [2, 3, 4]
        assert fifo.dropped == 2 and fifo.received == 5
        newest = Inbox(loop, depth=1)
        for i in range(10):
            newest.push(i)
        assert await newest.get() == 9 and newest.get_nowait() is None

    run(main())


def test_inbox_wakes_consumer_from_another_thread():
    async def main():
        n = 500
        inbox = Inbox(asyncio.get_running_loop(), depth=n)

        def produce():
            for i in range(n):
                inbox.push(i)

        threading.Thread(target=produce).start()
        got = [await inbox.get() for _ in range(n)]
        assert got == list(range(n))

    run(main())


def test_inbox_rejects_bad_depth():
    async def main():
        with pytest.raises(ValueError):
            Inbox(asyncio.get_running_loop(), depth=0)

    run(main())


def test_memory_bus_typed_pub_sub_fills_header():
    async def main():
        clock = SteppedClock(start_ns=1_000)
        bus = MemoryBus(clock)
        sub = bus.subscribe(CMD_VEL)
        pub = bus.publisher(CMD_VEL)
        pub.publish(CmdVel(linear_mps=0.4))
        msg = await sub.recv()
        assert msg.linear_mps == 0.4 and msg.seq == 1 and msg.stamp_ns == 1_000
        clock.advance(0.5)
        pub.publish(CmdVel(linear_mps=0.5, stamp_ns=77))
        msg = await sub.recv()
        assert msg.seq == 2 and msg.stamp_ns == 77
        assert sub.fresh() and sub.age_s() == 0.0
        clock.advance(1.0)
        assert not sub.fresh()  # cmd_vel at 15 Hz: stale after three periods
        assert [m.linear_mps for m in bus.messages(CMD_VEL)] == [0.4, 0.5]
        with pytest.raises(TypeError, match="carries CmdVel, not EStop"):
            pub.publish(EStop())

    run(main())


def test_memory_bus_wildcards_and_matching():
    async def main():
        bus = MemoryBus()
        front = bus.publisher(RGBD_TOPIC, cam="front")
        back = bus.publisher(RGBD_TOPIC, cam="back")
        assert not front.matching
        every = bus.subscribe(RGBD_TOPIC)  # all four cameras, newest of each
        only_back = bus.subscribe(RGBD_TOPIC, cam="back")
        assert front.matching
        front.publish(small_rgbd("front"))
        back.publish(small_rgbd("back"))
        back.publish(small_rgbd("back", seed=3))
        got = [(await every.recv_sample()) for _ in range(3)]
        assert [s.key for s in got] == ["cams/front/rgbd", "cams/back/rgbd", "cams/back/rgbd"]
        assert (await only_back.recv()).camera == "back"
        assert only_back.dropped == 1  # keep-newest: the first back frame was replaced
        only_back.close()
        every.close()
        assert not back.matching

    run(main())


def test_malformed_message_is_logged_dropped_and_service_keeps_running(caplog):
    """A service loop fed garbage, a wrong type and a wrong image size keeps serving good input."""

    async def echo_service(bus):
        sub = bus.subscribe(PATH, cam="front")
        pub = bus.publisher(CMD_VEL)
        while True:
            path = await sub.recv()
            pub.publish(CmdVel(angular_radps=path.heading_rad, ref_stamp_ns=path.stamp_ns))

    async def main():
        bus = MemoryBus()
        task = asyncio.create_task(serve("echo", echo_service, bus))
        await asyncio.sleep(0)
        out = bus.subscribe(CMD_VEL, depth=10)
        for bad in (b"\xc1\xc1", msgpack.packb({"camera": "front", "heading_rad": "left"}),
                    msgpack.packb({"camera": "front", "u_px": [1.0], "v_px": []})):
            bus.inject("path/front", bad)
            for _ in range(3):
                await asyncio.sleep(0)
        bus.publisher(PATH, cam="front").publish(DetectedPath(camera="front", heading_rad=0.25, stamp_ns=5))
        msg = await out.recv()
        assert msg.angular_radps == 0.25 and msg.ref_stamp_ns == 5
        assert not task.done()
        assert await bus.live_services() == ["echo"]
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    with caplog.at_level(logging.WARNING, logger="vinenav.bus"):
        run(main())
    text = caplog.text
    assert "dropped malformed message on path/front: not a msgpack payload" in text
    assert "field 'heading_rad'" in text
    assert "u_px, v_px and score must have the same length" in text


def test_stepped_clock_wakes_sleepers_in_order():
    async def main():
        clock = SteppedClock()
        woke = []

        async def sleeper(name, s):
            await clock.sleep(s)
            woke.append((name, clock.now_ns()))

        tasks = [asyncio.create_task(sleeper(n, s)) for n, s in (("b", 0.2), ("a", 0.1), ("c", 0.3))]
        await asyncio.sleep(0)
        clock.advance(0.15)
        await asyncio.sleep(0)
        assert woke == [("a", 150_000_000)]
        clock.set_ns(100)  # never backwards
        assert clock.now_ns() == 150_000_000
        clock.advance(1.0)
        await asyncio.gather(*tasks)
        assert [n for n, _ in woke] == ["a", "b", "c"]

    run(main())


def test_service_under_sim_clock_follows_clock_topic():
    async def ticker(bus):
        pub = bus.publisher(ESTOP)
        await bus.clock.sleep(0.5)
        pub.publish(EStop(reason="half a second of sim time"))

    async def main():
        bus = MemoryBus(SteppedClock())
        out = bus.subscribe(ESTOP)
        task = asyncio.create_task(serve("ticker", ticker, bus))
        clock_pub = bus.publisher(CLOCK)
        for tick in range(1, 10):
            clock_pub.publish(SimClock(stamp_ns=tick * 100_000_000, tick=tick))
            await asyncio.sleep(0.01)
        await task
        msg = out.poll()
        assert msg is not None and msg.stamp_ns == 500_000_000

    run(main())


def test_publisher_stamps_big_frames_through_reused_buffer():
    async def main():
        bus = MemoryBus()
        sub = bus.subscribe(RGBD_TOPIC, cam="front", depth=1)
        pub = bus.publisher(RGBD_TOPIC, cam="front")
        for seed in range(3):
            pub.publish(small_rgbd(w=200, h=100, seed=seed))
        frames = bus.messages(RGBD_TOPIC, cam="front")
        assert [f.rgb.array()[0, 0].tolist() for f in frames] == [small_rgbd(w=200, h=100, seed=s).rgb.array()[0, 0].tolist() for s in range(3)]
        assert (await sub.recv()).seq == 3

    run(main())


def test_encode_is_standard_msgpack_of_the_fields_in_declaration_order():
    """The wire format: a map of every field, the header first, that a plain msgpack reader
    decodes to the values sent (ints stay ints, floats stay floats, names as declared)."""
    msg = CmdVel(stamp_ns=1_700_000_000_123_456_789, seq=7, frame_id="base_link", linear_mps=0.25,
                 angular_radps=-0.5, ref_stamp_ns=42)
    got = msgpack.unpackb(encode(msg), raw=False)
    assert list(got) == ["stamp_ns", "seq", "frame_id", "valid", "linear_mps", "angular_radps", "ref_stamp_ns"]
    assert got == {"stamp_ns": 1_700_000_000_123_456_789, "seq": 7, "frame_id": "base_link", "valid": True,
                   "linear_mps": 0.25, "angular_radps": -0.5, "ref_stamp_ns": 42}
    assert isinstance(got["stamp_ns"], int) and isinstance(got["linear_mps"], float)
    assert encode(msg) == msgpack.packb(got, use_bin_type=True)


def test_recv_covering_waits_for_the_sample_a_tick_announces():
    async def main():
        bus = MemoryBus()
        sub = bus.subscribe(CMD_VEL, depth=10)
        pub = bus.publisher(CMD_VEL)
        pub.publish(CmdVel(stamp_ns=100))
        pub.publish(CmdVel(stamp_ns=200))
        assert (await sub.recv_covering(150)).stamp_ns == 200  # already pending: the newest

        async def later():
            await asyncio.sleep(0.05)
            pub.publish(CmdVel(stamp_ns=250))
            pub.publish(CmdVel(stamp_ns=300, linear_mps=0.3))

        asyncio.create_task(later())
        got = await sub.recv_covering(300, timeout_s=2.0)
        assert got.stamp_ns == 300 and got.linear_mps == 0.3
        assert await sub.recv_covering(400, timeout_s=0.05) is None

    run(main())


@pytest.mark.integration
def test_vinenav_nice_lowers_a_services_priority_and_rejects_bad_values():
    import subprocess
    import sys

    import pytest

    from vinenav.runtime.service import set_niceness

    code = "import os; from vinenav.runtime.service import set_niceness; a = os.nice(0); print(set_niceness('3') - a)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "3", out.stderr
    assert set_niceness(None) is None and set_niceness("") is None
    for bad in ("-5", "twenty", "40"):
        with pytest.raises(ValueError, match="VINENAV_NICE must be an integer from 0 to 19"):
            set_niceness(bad)


def test_shared_memory_frames_fall_back_when_the_pool_is_full_or_missing(monkeypatch):
    import os

    from schemas import FrameEncoder
    from vinenav.runtime import shm

    frame = small_rgbd(w=320, h=240)
    enc = FrameEncoder()
    parts, total = enc.parts(frame)
    assert bytes(enc.join(parts, total)) == encode(frame)  # the pieces are the standard encoding

    pool = shm.ShmFrames(4 << 20)  # room for ten such frames
    held = [pool.payload(parts, total) for _ in range(20)]  # a subscriber that never lets go
    assert held[0] is not None and held[0].to_bytes() == encode(frame)
    assert None in held and pool.fallbacks > 0 and pool.sent == sum(p is not None for p in held)
    del held
    assert pool.payload(parts, total) is not None  # buffers are reused once released

    assert shm.ShmFrames(0).payload(parts, total) is None  # VINENAV_SHM_MB=0: off
    monkeypatch.setattr(os, "statvfs", lambda p: os.statvfs_result((4096, 4096, 100, 10, 10, 0, 0, 0, 0, 255)))
    small = shm.ShmFrames(4 << 20)  # /dev/shm with 40 KB free (a container's default is often 64 MB)
    assert small.payload(parts, total) is None and small.payload(parts, total) is None and small.sent == 0

    assert shm.pool_bytes_from_env({}) == shm.DEFAULT_POOL_MB << 20
    assert shm.pool_bytes_from_env({"VINENAV_SHM_MB": "0"}) == 0
    for bad in ("lots", "-1", "99999"):
        with pytest.raises(ValueError, match="VINENAV_SHM_MB"):
            shm.pool_bytes_from_env({"VINENAV_SHM_MB": bad})


def test_a_subscription_counts_the_sequence_numbers_that_never_arrived():
    from vinenav.runtime.bus import Subscription

    async def main():
        sub = Subscription(CMD_VEL, CMD_VEL.keyexpr, Inbox(asyncio.get_running_loop(), depth=16), SteppedClock(),
                           lambda: None)
        for seq in (1, 2, 5, 6, 9):  # 3, 4, 7 and 8 lost on the way
            sub.push((CMD_VEL.key(), encode(CmdVel(seq=seq)), 0))
        lost = sub.gaps
        for seq in (1, 2):  # the publisher started again: a new sequence, not a gap
            sub.push((CMD_VEL.key(), encode(CmdVel(seq=seq)), 0))
        return lost, sub.gaps

    assert run(main()) == (4, 4)


def test_no_gaps_over_the_memory_bus():
    async def main():
        bus = MemoryBus()
        sub = bus.subscribe(CMD_VEL, depth=64)
        pub = bus.publisher(CMD_VEL)
        for _ in range(20):
            pub.publish(CmdVel())
        for _ in range(20):
            await sub.recv()
        return sub.gaps

    assert run(main()) == 0


def test_a_command_is_not_valid_while_the_odometry_it_rests_on_is_stale(caplog):
    """The control loop derives the command's validity from the inputs the controller names as
    required: odometry that stops coming makes the command invalid (the base stops) until it
    comes again."""
    from schemas import CLOCK, NAV_STATE, ODOM, NavState, Odometry, SimClock
    from vinenav.runtime.control import Output, run_controller

    class Ctl:
        def __init__(self, bus):
            self.odom = bus.subscribe(ODOM, depth=8)
            self.required = {"odom": (self.odom, 0.5)}
            self.n = 0

        async def pace(self):
            pass

        async def step(self, tick):
            self.odom.poll()
            self.n += 1
            return Output(0.3, 0.0, tick.now_ns, NavState(), key=(), now_ns=tick.now_ns,
                          done="end" if self.n == 40 else None)

    async def main():
        clock = SteppedClock()
        bus = MemoryBus(clock)
        cmds = bus.subscribe(CMD_VEL, depth=64)
        clk, odom = bus.publisher(CLOCK), bus.publisher(ODOM)
        ctl = asyncio.create_task(run_controller(bus, Ctl(bus), NAV_STATE))
        await asyncio.sleep(0)
        got = []
        for k in range(40):  # 0.1 s ticks; odometry on ticks 0-9 and 25-39
            clock.set_ns(k * 100_000_000)
            if k < 10 or k >= 25:
                odom.publish(Odometry(stamp_ns=clock.now_ns()))
            clk.publish(SimClock(stamp_ns=clock.now_ns(), tick=k, lockstep=True))
            got.append((await cmds.recv()).valid)
        return await ctl, got

    with caplog.at_level(logging.INFO, logger="vinenav.control"):
        done, valid = run(main())
    assert done == "end"
    assert valid[:15] == [True] * 15  # 0.5 s of grace after the last sample (tick 9)
    assert valid[15:25] == [False] * 10 and valid[25:] == [True] * 15
    assert "not valid: odom stale" in caplog.text and "valid again" in caplog.text
    # said once as it went stale, not again on each of the ten ticks its age grew
    assert caplog.text.count("not valid: odom stale") == 1 and caplog.text.count("valid again") == 1


def test_a_process_that_publishes_or_subscribes_what_it_does_not_declare_fails_at_start():
    """Every process's node (services/<name>/node.py) is a contract: the runtime hands out only
    its declared publishers and subscriptions, and a process asking for any other fails at start,
    naming the topic and the file; the simulator's clock is the runtime's own."""
    import importlib

    from schemas import CLOCK, CMD_VEL, NAV_STATE, PATH
    from vinenav.runtime import MemoryBus
    from vinenav.runtime.bus import Contract, UndeclaredTopic
    from vinenav.runtime.service import serve

    node = importlib.import_module("services.perception.node")
    bus = MemoryBus()
    bus.contract = Contract.of("perception", node.INPUTS, node.OUTPUTS)

    async def rogue(b):
        b.publisher(PATH, cam="front")  # declared
        b.subscribe(NAV_STATE)  # declared
        b.subscribe(CLOCK)  # the runtime's
        b.publisher(CMD_VEL)  # perception does not command the base

    with pytest.raises(UndeclaredTopic, match=r"perception publishes cmd_vel, which its OUTPUTS do not declare "
                                              r"\(services/perception/node.py"):
        asyncio.run(serve("perception", rogue, bus))

    async def deaf(b):
        b.subscribe(CMD_VEL)

    with pytest.raises(UndeclaredTopic, match="perception subscribes to cmd_vel, which its INPUTS"):
        asyncio.run(serve("perception", deaf, bus))
    bus.close()


def test_every_process_node_is_light_and_the_graph_reads_it_without_torch():
    """``vinenav topics --graph`` parses a compose file's commands and reads each process's
    contract from its node.py: with torch and ONNX Runtime missing, it still runs."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['torch'] = None; sys.modules['onnxruntime'] = None\n"
            "from vinenav.launcher.graph import compose_graph\n"
            "for f in ('compose/sim.yaml', 'compose/robot.yaml'):\n"
            "    g = compose_graph(f); print(f, len(g.nodes), len(g.edges), len(g.missing))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    sim = out.stdout.splitlines()[0].split()
    assert int(sim[1]) >= 3 and int(sim[2]) > 5 and sim[3] == "0", out.stdout
