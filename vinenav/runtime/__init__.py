"""Service runtime: Zenoh config, the Zenoh->asyncio bridge, typed buses, clocks, process runner."""

from vinenav.runtime.bus import (
    Bus,
    MemoryBus,
    Publisher,
    RawSubscription,
    Sample,
    ServiceWatch,
    Subscription,
    ZenohBus,
)
from vinenav.runtime.clock import Clock, MonotonicClock, SteppedClock
from vinenav.runtime.config import (
    DEFAULT_HUB,
    ZenohConfigError,
    ZenohOptions,
    build_config,
    free_local_endpoint,
    open_session,
)
from vinenav.runtime.inbox import Inbox
from vinenav.runtime.service import run_loop, run_service, serve, setup_logging
