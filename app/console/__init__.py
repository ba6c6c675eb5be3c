"""The browser operator console (viser): run, supervise and tune grasps live.

`add_arguments(parser)` and `run_console(args)` back `tacdexgrasp console`;
`run_replay(path, args)` backs `tacdexgrasp replay FILE.rrd`; `perf.run_console_bench()`
backs `tacdexgrasp perf console`. See server.py and replay.py for what the browser shows.
"""

from app.console.options import add_arguments
from app.console.replay import run_replay
from app.console.server import Console, run_console

__all__ = ["Console", "add_arguments", "run_console", "run_replay"]
