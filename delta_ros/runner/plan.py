"""The plan of a run: which nodes, with which parameters, names and remappings (no ROS imports).

Several robots in one domain: each run gets a namespace (``/robot1``); every
node runs under it (``__ns:=``), and its sim clock is ``NAMESPACE/clock``
(``/clock:=NAMESPACE/clock`` for every node: the simulator publishes there and
the others' ``use_sim_time`` listens there), so two lock-step robots never
hear each other's time.  ``/diagnostics`` stays global (statuses carry the
node's full name).
"""
from __future__ import annotations

from .options import RunOptions


def node_names(opts: RunOptions) -> tuple:
    """The nodes of the mode, upstream first."""
    names = ["trajectory_generator", "inverse_kinematics"]
    if opts.mode in ("sim", "emulated"):
        names += ["controller", "simulator"]
    if opts.mode in ("emulated", "hardware"):
        names.append("stepper_bridge")
    return tuple(names)


def node_parameters(opts: RunOptions) -> dict:
    """Parameters of every node of the run, by node name (plain values)."""
    sim_time = opts.clock == "sim"
    # sim clock: points at every control tick, so the run is the core's run exactly; wall
    # clock: 100 points/s and the controller's quintic interpolation in between (as with
    # joint_trajectory_controller: < 1e-10 m off on the reference circles), which keeps the
    # processing of the trajectory from stalling a one-process loop
    traj_rate = opts.trajectory_rate_hz or (opts.rate_hz if sim_time else min(opts.rate_hz, 100.0))
    n_samples = opts.duration_s * traj_rate
    # sim clock: long runs go out in 1 s windows (small messages, bounded memory); wall
    # clock: in one message up to 60 s (processing a window stalls a one-process loop),
    # started far enough ahead for IK and controller to have it before its first point.
    # With the stepper bridge, one message up to 60 000 samples as well: the board runs each
    # trajectory it gets as a move of its own (its axes stop at the end of each)
    bridge = "stepper_bridge" in node_names(opts)
    windowed = n_samples > (5000 if sim_time and not bridge else 60_000)
    # (the processing, mostly the (de)serialization of the trajectories in four nodes, took
    # 0.4-0.55 ms per sample at a load average of 3-4 on 2 vCPUs: 1.3-1.7 s for a 30 s run,
    # past a lead of 2e-4 s per sample, so the loop stalled inside the scored window)
    lead_s = 1.0 + 6e-4 * min(n_samples, 60_000)
    gen = dict(robot=opts.robot, path=opts.path, period_s=float(opts.period_s),
               duration_s=float(opts.duration_s), sample_rate_hz=float(traj_rate),
               window_s=1.0 if windowed else 0.0, use_sim_time=sim_time,
               # started by the runner once every consumer is subscribed (volatile subscriptions)
               autostart=False, start_delay_s=0.0 if sim_time else lead_s)
    params = {
        "trajectory_generator": gen,
        "inverse_kinematics": dict(robot=opts.robot, use_sim_time=sim_time),
    }
    if opts.mode in ("sim", "emulated"):
        params["controller"] = dict(robot=opts.robot, controller=opts.controller,
                                    design_model=int(opts.design_model), gains=opts.gains,
                                    # lock step: wait for the trajectory instead of holding
                                    hold_without_trajectory=not sim_time, use_sim_time=sim_time,
                                    # an overloaded machine lags behind real time: refuse only
                                    # states that are really old
                                    max_state_age_s=0.5 if sim_time else 5.0)
        sim = dict(robot=opts.robot, rate_hz=float(opts.rate_hz), clock=opts.clock,
                   perturbed=bool(opts.perturbed),
                   # wall clock: the runner stops it when the path has been run
                   duration_s=float(opts.duration_s) if sim_time else 0.0,
                   marker_rate_hz=20.0 if (opts.record or opts.markers) else 0.0,
                   # the lock step runs on joint_states/effort_commands; the other nodes only
                   # need the time now and then
                   clock_rate_hz=100.0 if sim_time else 0.0)
        if opts.start is not None:
            sim["initial_position"] = [float(x) for x in opts.start]
        if opts.processes:
            sim["autostart"] = False          # started by the runner once it is connected
        params["simulator"] = sim
    if opts.mode in ("emulated", "hardware"):
        # the board runs in real time whatever the pipeline's clock; the emulator (or a
        # robot put at home by hand) starts at the home pose
        params["stepper_bridge"] = dict(robot=opts.robot, autostart=True,
                                        home_on_activate=opts.mode == "emulated",
                                        # an emulator sharing a loaded machine with the pipeline
                                        # may see late heartbeats; a real board keeps the default
                                        **({"watchdog_s": 1.0} if opts.mode == "emulated" else {}),
                                        # the firmware's identity is below the fast circles' step rates:
                                        # the bridge slows what exceeds them (as --time-scale does)
                                        **({"time_scale": True} if opts.board == "firmware" else {}),
                                        **({"port": opts.port} if opts.port else {}))
    return params


def bridge_remap(opts: RunOptions) -> list:
    """With a simulator, the bridge's joint_states go to NAMESPACE/stepper/joint_states (no clash)."""
    if opts.mode != "emulated":
        return []
    return ["-r", f"joint_states:={opts.namespace}/stepper/joint_states"]


def clock_topic(opts: RunOptions) -> str:
    return f"{opts.namespace}/clock"


def namespace_args(opts: RunOptions) -> list:
    """ROS arguments that put a node under the run's namespace and clock ([] without one)."""
    if not opts.namespace:
        return []
    return ["-r", f"__ns:={opts.namespace}", "-r", f"/clock:={clock_topic(opts)}"]


def ros_args(opts: RunOptions, name: str) -> list:
    """Remapping arguments of node ``name`` (without the leading --ros-args)."""
    return namespace_args(opts) + (bridge_remap(opts) if name == "stepper_bridge" else [])


def qualified(opts: RunOptions, name: str) -> str:
    """Full name of a node or topic of the run: /robot1/simulator, /simulator."""
    return f"{opts.namespace}/{name.lstrip('/')}"
