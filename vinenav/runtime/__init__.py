"""Service runtime: Zenoh config, the Zenoh->asyncio bridge, typed buses, clocks, process runner."""

from .bus import Bus, MemoryBus, Publisher, RawSubscription, Sample, ServiceWatch, Subscription, ZenohBus
from .clock import Clock, MonotonicClock, SteppedClock
from .config import DEFAULT_HUB, ZenohConfigError, ZenohOptions, build_config, free_local_endpoint, open_session
from .inbox import Inbox
from .service import run_loop, run_service, serve, setup_logging
