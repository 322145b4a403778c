import asyncio
import json
import socket

import pytest
from conftest import free_port

from schemas import CMD_VEL, CmdVel
from vinenav.runtime import (
    ZenohBus,
    ZenohConfigError,
    ZenohOptions,
    build_config,
    open_session,
)


def test_default_config_is_loopback_peer_without_multicast():
    conf = build_config(ZenohOptions(), ["tcp/127.0.0.1:7447"], [])
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]


def test_options_from_environment():
    opts = ZenohOptions.from_env({"VINENAV_ZENOH_CONNECT": "tcp/10.0.0.2:7447, tcp/10.0.0.3:7447",
                                  "VINENAV_ZENOH_LISTEN": "tcp/0.0.0.0:7447"})
    assert opts.connect == ["tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447"]
    assert opts.listen == ["tcp/0.0.0.0:7447"] and opts.explicit
    assert ZenohOptions.from_env(opts.to_env()) == opts
    assert not ZenohOptions.from_env({}).explicit


@pytest.mark.integration
@pytest.mark.parametrize("opts, message", [
    (ZenohOptions(connect=["127.0.0.1:7447"]), "connect: '127.0.0.1:7447' is not a Zenoh endpoint"),
    (ZenohOptions(listen=["tcp"]), "listen: 'tcp' is not a Zenoh endpoint"),
    (ZenohOptions(mode="server", listen=["tcp/127.0.0.1:0"]), "VINENAV_ZENOH_MODE: 'server'"),
    (ZenohOptions(config_file="/nonexistent/zenoh.json5"), "zenoh config file /nonexistent/zenoh.json5 does not exist"),
])
def test_bad_zenoh_options_name_the_problem(opts, message):
    with pytest.raises(ZenohConfigError, match=message):
        open_session(opts)


@pytest.mark.integration
def test_config_file_is_used(tmp_path):
    port = free_port()
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:%d"] }, scouting: { multicast: { enabled: false } } }' % port)
    s = open_session(ZenohOptions(config_file=str(f)))
    try:
        with socket.socket() as probe, pytest.raises(OSError):
            probe.bind(("127.0.0.1", port))  # the session listens where the file says
    finally:
        s.close()


@pytest.mark.integration
def test_hub_is_taken_over_when_its_holder_exits():
    """First session holds the well-known port; when it closes the others keep talking, and the
    next session to open takes the port over and joins them."""
    hub = f"tcp/127.0.0.1:{free_port()}"

    async def exchange(a: ZenohBus, b: ZenohBus, value: float) -> float:
        sub = b.subscribe(CMD_VEL)
        pub = a.publisher(CMD_VEL)
        for _ in range(100):
            pub.publish(CmdVel(linear_mps=value))
            try:
                return (await asyncio.wait_for(sub.recv(), 0.1)).linear_mps
            except TimeoutError:
                continue
        raise AssertionError("no message within 10 s")

    async def main():
        first = ZenohBus(open_session(ZenohOptions(hub=hub)))
        second = ZenohBus(open_session(ZenohOptions(hub=hub)))
        third = ZenohBus(open_session(ZenohOptions(hub=hub)))
        assert await exchange(second, third, 0.1) == 0.1
        first.close()
        assert await exchange(third, second, 0.2) == 0.2
        fourth = ZenohBus(open_session(ZenohOptions(hub=hub)))  # takes the free hub port
        assert await exchange(fourth, second, 0.3) == 0.3
        assert await exchange(third, fourth, 0.4) == 0.4
        for b in (second, third, fourth):
            b.close()

    asyncio.run(asyncio.wait_for(main(), 60))


@pytest.mark.integration
def test_publisher_matching_follows_remote_subscribers():
    hub = f"tcp/127.0.0.1:{free_port()}"

    async def main():
        a = ZenohBus(open_session(ZenohOptions(hub=hub)))
        b = ZenohBus(open_session(ZenohOptions(hub=hub)))
        pub = a.publisher(CMD_VEL)
        await asyncio.sleep(0.3)
        assert pub.matching is False
        sub = b.subscribe(CMD_VEL)
        for _ in range(50):
            if pub.matching:
                break
            await asyncio.sleep(0.05)
        assert pub.matching is True
        sub.close()
        for _ in range(50):
            if not pub.matching:
                break
            await asyncio.sleep(0.05)
        assert pub.matching is False
        a.close()
        b.close()

    asyncio.run(asyncio.wait_for(main(), 30))
