"""``subsume sim view``: watch a simulated run live in a browser.

A small HTTP server on 127.0.0.1 serves one page: the world's walls as SVG, and the robot (its pose
from the simulator's ground truth on ``subsume/<robot>/sim/pose``) with its trail, refreshed ten
times a second. Nothing here is needed to run a robot.
"""

from __future__ import annotations

import json
import threading
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from .bus import keys
from .bus.messages import Odometry, decode
from .errors import MessageError
from .sim.world import World

PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>subsume: {name}</title>
<style>body{{font-family:sans-serif;margin:12px}} svg{{border:1px solid #ccc;background:#fff}}</style></head>
<body><h3>subsume — {name} <small id="info"></small></h3>
<svg id="w" viewBox="{x0} {y0} {w} {h}" width="{pw}" height="{ph}">
<g transform="scale(1,-1) translate(0,{flip})">{walls}
<polyline id="trail" fill="none" stroke="#1f77b4" stroke-width="0.04" points=""/>
<g id="robot"><circle r="0.2" fill="#1f77b4" fill-opacity="0.35" stroke="#1f77b4" stroke-width="0.03"/>
<line x1="0" y1="0" x2="0.3" y2="0" stroke="#d62728" stroke-width="0.05"/></g></g></svg>
<script>
async function tick() {{
  try {{
    const s = await (await fetch('/state')).json();
    document.getElementById('trail').setAttribute('points', s.trail.map(p => p.join(',')).join(' '));
    if (s.pose) {{
      const [x, y, th] = s.pose;
      document.getElementById('robot').setAttribute('transform',
        `translate(${{x}},${{y}}) rotate(${{th * 180 / Math.PI}})`);
      document.getElementById('info').textContent =
        `t=${{s.t.toFixed(1)}} s  collisions=${{s.collisions}}  v=${{s.v.toFixed(2)}} w=${{s.w.toFixed(2)}}`;
    }}
  }} catch (e) {{ document.getElementById('info').textContent = 'waiting for the simulator…'; }}
  setTimeout(tick, 100);
}}
tick();
</script></body></html>"""


class Viewer:
    def __init__(self, bus: Any, robot: str, world: World, trail: int = 4000) -> None:
        self.world = world
        self.lock = threading.Lock()
        self.state: dict[str, Any] = {"pose": None, "trail": [], "t": 0.0, "collisions": 0, "v": 0.0, "w": 0.0}
        self.trail: deque[tuple[float, float]] = deque(maxlen=trail)
        bus.subscribe(keys.sim(robot, "pose"), self.on_pose)

    def on_pose(self, _key: str, payload: bytes) -> None:
        try:
            h, m = decode(payload)
        except MessageError:
            return
        if isinstance(m, Odometry):
            with self.lock:
                self.trail.append((round(m.x, 3), round(m.y, 3)))
                self.state.update(pose=(m.x, m.y, m.theta), t=h.stamp, collisions=int(m.s), v=m.v, w=m.w)

    def page(self) -> str:
        x0, y0, x1, y1 = self.world.bounds()
        pad = 0.5
        walls = "".join(
            f'<line x1="{a[0]}" y1="{a[1]}" x2="{b[0]}" y2="{b[1]}" stroke="black" stroke-width="0.1"/>'
            for a, b in self.world.static_segments()
        )
        w, h = x1 - x0 + 2 * pad, y1 - y0 + 2 * pad
        scale = 60
        return PAGE.format(
            name=self.world.name, x0=x0 - pad, y0=-(y1 + pad), w=w, h=h, pw=w * scale, ph=h * scale, flip=0, walls=walls
        )

    def snapshot(self) -> str:
        with self.lock:
            return json.dumps({**self.state, "trail": list(self.trail)})

    def serve(self, port: int) -> ThreadingHTTPServer:
        viewer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                body = (viewer.snapshot() if self.path == "/state" else viewer.page()).encode()
                self.send_response(200)
                ctype = "application/json" if self.path == "/state" else "text/html; charset=utf-8"
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:
                pass

        return ThreadingHTTPServer(("127.0.0.1", port), Handler)
