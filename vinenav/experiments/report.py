"""``vinenav report RUN.mcap ... -o REPORT.html``: one self-contained HTML page per set of trials.

The page holds the evaluation in the paper's Table 2 layout (``evaluate.py``), the trajectory
plot (also written beside the page as PNG), the interventions and help requests, the lane state
transitions of each trial, and a few camera frames of the first recording with the detected path
drawn in: the per-row peaks of the heatmap (coloured by score) and the state, lane and path
figures at that moment. Frames need ``cams/<cam>/rgbd`` in the recording (``vinenav demo`` and
``vinenav navigate`` record the front camera every few seconds); without them the page says so.
"""

from __future__ import annotations

import argparse
import base64
import html
import sys
from pathlib import Path

import numpy as np

from vinenav.experiments.metrics import PARTS, EvaluateError, evaluate
from vinenav.mapping.fieldmap import FieldMapError


def _b64(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode()}"


def draw_path(rgb: np.ndarray, path, caption: str) -> np.ndarray:
    """BGR image: the frame with the path's peaks (green = high score) and a caption."""
    import cv2

    img = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    h = img.shape[0]
    scale = max(1, round(h / 240))
    if path is not None and len(path.u_px):
        pts = np.stack([np.asarray(path.u_px), np.asarray(path.v_px)], -1)
        good = np.asarray(path.score) >= 0.3
        if good.sum() >= 2:
            cv2.polylines(img, [np.round(pts[good]).astype(np.int32).reshape(-1, 1, 2)], False, (255, 255, 255),
                          scale, cv2.LINE_AA)
        for (u, v), sc in zip(pts, path.score):
            c = (0, int(255 * sc), int(255 * (1 - sc)))
            cv2.circle(img, (int(round(u)), int(round(v))), 2 * scale, c, -1, cv2.LINE_AA)
    cv2.rectangle(img, (0, 0), (img.shape[1], 16 * scale), (0, 0, 0), -1)
    cv2.putText(img, caption, (4, 12 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale, (255, 255, 255), scale,
                cv2.LINE_AA)
    return img


def pick_frames(recording: str | Path, count: int = 6) -> list[tuple[float, str, np.ndarray, object, object]]:
    """Up to ``count`` camera frames spread over the run: (t_s, camera, rgb, path, nav state)."""
    from schemas import CLOCK, NAV_STATE, PATH, RGBD_TOPIC, decode, topic_of
    from schemas.codec import DecodeError
    from vinenav.recording.mcapio import read_messages

    stamps: list[tuple[int, str]] = []
    with_path: set[tuple[int, str]] = set()
    for m in read_messages(recording):
        topic = topic_of(m.key)
        if topic is RGBD_TOPIC:
            stamps.append((m.publish_time_ns, m.key))
        elif topic is PATH:
            try:
                p = decode(m.key, m.payload)
            except DecodeError:
                continue
            with_path.add((p.ref_stamp_ns, RGBD_TOPIC.key(cam=p.camera)))
    if not stamps:
        return []
    # frames with the path found in them show most; the others only if there are too few
    shown = [s for s in stamps if s in with_path]
    stamps = shown if len(shown) >= count else stamps
    want = set(np.linspace(0, len(stamps) - 1, min(count, len(stamps))).round().astype(int).tolist())
    chosen = {k for i, k in enumerate(stamps) if i in want}
    frames, paths, nav, last_nav = [], {}, {}, None
    t0 = None
    for m in read_messages(recording):
        topic = topic_of(m.key)
        try:
            if topic is NAV_STATE:
                last_nav = decode(m.key, m.payload)
            elif topic is PATH:
                p = decode(m.key, m.payload)
                paths[(p.camera, p.ref_stamp_ns)] = p
            elif topic is RGBD_TOPIC and (m.publish_time_ns, m.key) in chosen:
                f = decode(m.key, m.payload)
                frames.append((f.stamp_ns, f.camera, f.rgb.array().copy()))
                nav[f.stamp_ns] = last_nav
            elif m.key == CLOCK.key() and t0 is None:
                t0 = decode(m.key, m.payload).stamp_ns
        except DecodeError:
            continue
    t0 = t0 if t0 is not None else (frames[0][0] if frames else 0)
    return [((s - t0) / 1e9, cam, rgb, paths.get((cam, s)), nav.get(s)) for s, cam, rgb in frames]


def _table_html(trials: list[dict]) -> str:
    head = ("<tr><th rowspan=2></th><th rowspan=2>#Intervention</th>"
            "<th colspan=3>Positional deviation (mean ± std, max) (m)</th>"
            "<th colspan=3>Heading deviation (mean ± std, max) (°)</th></tr>"
            "<tr>" + "".join(f"<th>{c}</th>" for c in ("Row tracking", "Exiting", "Entering") * 2) + "</tr>")

    def cell(s):
        return "-" if s["mean"] is None else f"{s['mean']:.2f} ± {s['std']:.2f}, {s['max']:.2f}"

    rows = "".join(
        f"<tr><td>{html.escape(t['name'])}</td><td>{t['interventions']}</td>"
        + "".join(f"<td>{cell(t['position_m'][p])}</td>" for p in PARTS)
        + "".join(f"<td>{cell(t['heading_deg'][p])}</td>" for p in PARTS) + "</tr>" for t in trials)
    return f"<table>{head}{rows}</table>"


def transitions(recording: str | Path) -> list[tuple[float, str, str, str]]:
    from schemas import CLOCK, NAV_STATE, decode
    from schemas.codec import DecodeError
    from vinenav.recording.mcapio import read_messages

    out, last, t0 = [], None, None
    for m in read_messages(recording):
        if m.key == CLOCK.key() and t0 is None:
            t0 = decode(m.key, m.payload).stamp_ns
        if m.key != NAV_STATE.key():
            continue
        try:
            s = decode(m.key, m.payload)
        except DecodeError:
            continue
        if (s.state, s.lane_id) != last:
            last = (s.state, s.lane_id)
            t0 = s.stamp_ns if t0 is None else t0
            out.append(((s.stamp_ns - t0) / 1e9, s.state.name, s.lane_id, s.reason))
    return out


def report(recordings: list[str], out: str, field_map: str | None = None, reference: str | None = None,
           frames: int = 6, title: str = "vinenav trial report") -> Path:
    import cv2

    out_p = Path(out)
    out_p.parent.mkdir(parents=True, exist_ok=True)
    png = out_p.with_suffix(".png")
    _, ev = evaluate(recordings, field_map, reference, json_out=str(out_p.with_suffix(".json")),
                     plot_out=str(png), quiet=True)
    parts = [f"<h1>{html.escape(title)}</h1>",
             "<p>Trajectory analysis as the paper's Table 2: RTK fixes (gps/rtk) at 1 Hz, moved to base_link; "
             "exiting / entering = within 12 m of a lane end; mean ± std of |deviation|, signed maximum.</p>",
             _table_html(ev["trials"])]
    for t in ev["trials"]:
        for w in t["where"]:
            at = "" if w["e_m"] is None else f" at e={w['e_m']:.1f} m, n={w['n_m']:.1f} m"
            parts.append(f"<p class=bad>{html.escape(t['name'])}: intervention t={w['t_s']:.1f} s{at}: "
                         f"{html.escape(w['what'])}</p>")
    parts.append(f"<h2>Trajectories</h2><img src='{_b64(png.read_bytes(), 'image/png')}' style='max-width:100%'>")
    first = [r.rpartition("=")[2] if "=" in r and not Path(r).exists() else r for r in recordings][0]
    shots = pick_frames(first, frames)
    parts.append(f"<h2>Camera frames ({html.escape(Path(first).parent.name or first)})</h2>")
    if not shots:
        parts.append("<p>No camera frames in this recording (record cams/front/rgbd, e.g. with "
                     "<code>--every cams/*/rgbd=5</code>).</p>")
    for t_s, cam, rgb, path, nav in shots:
        state = f"{nav.state.name} {nav.lane_id}" if nav is not None else "-"
        fig = (f"{path.confidence:.2f} conf, {np.degrees(path.heading_rad):+.1f} deg, {path.offset_m:+.2f} m"
               if path is not None and path.found else "no path")
        img = draw_path(rgb, path, f"t={t_s:.0f} s {cam} {state}")
        ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85])
        parts.append(f"<figure><img src='{_b64(jpg.tobytes(), 'image/jpeg')}'><figcaption>t = {t_s:.1f} s, "
                     f"{cam} camera, {html.escape(state)}: {html.escape(fig)}</figcaption></figure>")
    for r in recordings:
        path = r.rpartition("=")[2] if "=" in r and not Path(r).exists() else r
        rows = "".join(f"<tr><td>{t:.1f}</td><td>{s}</td><td>{ln}</td><td>{html.escape(why)}</td></tr>"
                       for t, s, ln, why in transitions(path))
        if rows:
            parts.append(f"<h2>Lane states: {html.escape(str(path))}</h2><table><tr><th>t (s)</th><th>state</th>"
                         f"<th>lane</th><th>why</th></tr>{rows}</table>")
    style = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto} table{border-collapse:collapse;"
             "margin:1em 0} td,th{border:1px solid #bbb;padding:3px 8px;font-size:13px} figure{display:inline-block;"
             "margin:6px} figcaption{font-size:12px} .bad{color:#b00}")
    out_p.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
                     f"<style>{style}</style></head><body>{''.join(parts)}</body></html>")
    return out_p


def main(args) -> int:
    try:
        p = report(args.recordings, args.output, args.field, args.reference, args.frames, args.title)
    except (EvaluateError, FieldMapError) as e:
        print(f"vinenav report: {e}", file=sys.stderr)
        return 2
    print(f"report: {p} (plot {p.with_suffix('.png')}, evaluation {p.with_suffix('.json')})")
    return 0


# ---------------------------------------------------------------------------- the command line


def arguments_report(s: argparse.ArgumentParser) -> None:
    s.add_argument("recordings", nargs="+", metavar="RUN.mcap", help="trial recordings; LABEL=RUN.mcap names a row")
    s.add_argument("-o", "--output", default="report.html", help="REPORT.html (the plot and JSON are written beside it)")
    s.add_argument("--field", help="FIELD.geojson (default: vineyard/field.geojson beside each recording)")
    s.add_argument("--reference", metavar="RTK.mcap", help="the RTK reference trial, a row of its own")
    s.add_argument("--frames", type=int, default=6, help="camera frames shown, spread over the first recording")
    s.add_argument("--title", default="vinenav trial report")


def run_report(args: argparse.Namespace) -> int:
    return main(args)
