
import argparse

# ---------------------------------------------------------------------------- the command line


def arguments_bench(s: argparse.ArgumentParser) -> None:
    s.add_argument("name", choices=["bus", "sim", "annotate", "perception", "bev", "import"])
    s.add_argument("--weights", help="perception: WEIGHTS.pt (default: the packaged weights)")
    s.add_argument("--backend", choices=["onnx", "int8"], default="int8", help="perception: the deployed backend")
    s.add_argument("--frames", type=int, default=300, help="frames per path in the latency phase (bus, perception)")
    s.add_argument("--rate", type=float, default=30.0, help="Hz per path in the latency phase")
    s.add_argument("--seconds", type=float, default=3.0, help="length of the throughput phase (bus; perception: of the four cameras at 15 Hz)")
    s.add_argument("--no-options", action="store_true", help="sim: leave out the cost of each option of the look")
    s.add_argument("--bag-seconds", type=float, default=20.0, help="import: length of the bag (default 20 s)")
    s.add_argument("--runs", type=int, default=3, help="import: read and import runs, the median reported (default 3)")


def run_bench(args: argparse.Namespace) -> int:
    if args.name == "sim":
        from bench.sim import main as bench_sim

        return bench_sim(options=not args.no_options)
    if args.name == "bev":
        from bench.bev import main as bench_bev

        return bench_bev()
    if args.name == "perception":
        from bench.perception import main as bench_perception

        return bench_perception(args.weights, args.frames, args.backend, args.seconds)
    if args.name == "import":
        from bench.rosimport import main as bench_import

        return bench_import(args.bag_seconds, args.runs)
    if args.name == "annotate":
        from bench.annotate import main as bench_annotate

        return bench_annotate()
    from bench.bus import main as bench_bus

    return bench_bus(args.frames, args.rate, args.seconds)
