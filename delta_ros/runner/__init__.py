"""``delta-ros run``: the pipeline without a launch file (see ``orchestration``).

options        RunOptions, the command line
plan           which nodes, their parameters, names and remappings
processes      the board emulator and child-process nodes
executor       the hot/cold executor of a one-process pipeline
orchestration  run(): a ``delta_ros.Pipeline`` run to the end of its path; main()
summary        the scored figures, as a dict and as text
"""
from .options import BOARDS, MODES, RunError, RunOptions, parse_args
from .orchestration import RunResult, main, run
from .plan import bridge_remap, node_names, node_parameters, qualified, ros_args
from .summary import format_summary, summarise

__all__ = ["BOARDS", "MODES", "RunError", "RunOptions", "RunResult", "bridge_remap", "format_summary",
           "main", "node_names", "node_parameters", "parse_args", "qualified", "ros_args", "run",
           "summarise"]
