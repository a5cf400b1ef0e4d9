"""`twin view`: a forward run in the browser, through MuJoCo Studio's web viewer.

Modules: `replay` (the run's states and signals at a cycle time; the play/pause/speed/seek clock; numpy
only), `panels` (the Studio viewer plugin that draws the ImGui/ImPlot panels), `server` (binding, the main
loop, a clean stop). `open_view` is the one entry point the command calls.

What Studio does and what this package adds: Studio (``mujoco.studio``, shipped with MuJoCo 4.x) serves the
page, streams the scene state and its own UI (camera, rendering, visualisation settings) to the browser.
Its plugin API (`ViewerPlugin.submit_hosted_gui` inside a `BuildGuiEvent`) lets Python draw Dear ImGui
windows and ImPlot plots into that UI; the panels are such windows. Studio's own simulation controls are
not used: nothing is simulated while viewing (a live `twin view` runs the forward model first, as `twin run`
does, then replays it), so its pause/step buttons do not move the replay: the *Replay* panel does.
"""

from __future__ import annotations

from typing import Any

from twin.view.replay import PLAY_SPEEDS, Replay, ReplayClock, Sample

__all__ = ["PLAY_SPEEDS", "Replay", "ReplayClock", "Sample", "open_view", "replay_from_run_dir", "replay_from_result"]


def replay_from_run_dir(folder: Any) -> tuple[Replay, Any, dict[str, Any]]:
    """The replay of a saved forward run folder (`twin run ... --out DIR`), with its parameters and summary.

    Raises:
        TwinInputError: not a run folder, no trajectory.npz, a backward run, or unreadable files.
    """
    from pathlib import Path

    from twin.errors import TwinInputError, param
    from twin.io import find_trajectory, load_run_params, read_summary
    from twin.render.record import RunRecord
    from twin.view.panels import finite_or_none

    run_dir = Path(folder)
    if not run_dir.is_dir():
        raise TwinInputError(f"run folder '{run_dir}' does not exist")
    summary_here = read_summary(run_dir)
    if summary_here.get("model") == "backward":
        raise TwinInputError(f"'{run_dir}' holds a backward run, which has no states to show; save a forward run "
                             f"(twin run dyno {param('cycle')} NAME {param('out')} DIR)")
    traj = find_trajectory(run_dir)
    summary = read_summary(traj.parent)
    if summary.get("model") not in (None, "forward"):
        raise TwinInputError(f"'{traj.parent}' holds a {summary['model']} run; `twin view` needs the forward model")
    params = load_run_params(traj.parent)
    record = RunRecord.from_npz(traj, summary, vehicle=params.name)
    first = finite_or_none((summary.get("trace") or {}).get("first_infeasible_s"))
    return Replay(record, first), params, summary


def replay_from_result(result: Any, params: Any) -> Replay:
    """The replay of a forward `RunResult` (with its trajectory)."""
    from twin.render.record import RunRecord
    from twin.view.panels import finite_or_none

    record = RunRecord.from_result(result, params)
    first = finite_or_none((result.summary.get("trace") or {}).get("first_infeasible_s"))
    return Replay(record, first)


def open_view(replay: Replay, scene: Any, params: Any, *, host: str, port: int, at_s: float | None = None,
              playing: bool = True, speed: float = 1.0, title: str = "", on_ready: Any = None,
              stop: Any = None) -> None:
    """Serve `replay` in the scene until Ctrl-C, SIGTERM or `stop` (see `twin.view.server.serve`).

    Raises:
        TwinInputError: the scene does not load or match the run, or the address cannot be bound.
    """
    import mujoco

    from twin.components import build_components
    from twin.errors import TwinInputError, param
    from twin.forward.sim import build_model
    from twin.view.panels import efficiency_contours, make_panel_plugin
    from twin.view.server import serve

    model, _ = build_model(scene, params)  # the full scene (geoms, lights, cameras) with the run's numbers
    nq = replay.record.qpos.shape[1]
    if model.nq != nq:
        raise TwinInputError(f"the scene '{scene}' has {model.nq} positions but the run saved {nq}; replay it in "
                             f"the scene it was run in ({param('scene')})")
    clock = ReplayClock(replay.start_s, replay.end_s, at_s=at_s, playing=playing, speed=speed)
    motor_map = efficiency_contours(build_components(params))
    panels = make_panel_plugin(replay, clock, motor_map, title or "twin view")

    def pose(data: Any, t_s: float) -> None:
        data.qpos[:] = replay.qpos(t_s)
        data.qvel[:] = 0.0
        data.time = float(t_s)
        mujoco.mj_kinematics(model, data)

    serve(model, pose, clock, [panels], host=host, port=port, title=title or "twin view", on_ready=on_ready,
          stop=stop)
