"""Figure 1: success rate against environment steps, one panel per task, mean and 95% CI over seeds (rliable)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_boos.run_folder import is_finished, read_evaluations

METHOD_LABELS = {"bc": "BC only", "tdmpc-ft": "TD-MPC fine-tuning", "boos": "BOOS (ours)", "tdmpc": "TD-MPC"}


def collect_curves(results: str | Path) -> dict[str, dict[str, dict[int, np.ndarray]]]:
    """``{env: {method: {seed: (n_evals, 2) array of (env_steps, success_rate)}}}`` from a results folder.

    Environment steps are the ``env_steps`` column (agent steps x action repeat); files without it (older runs)
    count agent steps. A file with two rows for one step is an error naming it. A run folder with ``config.json`` but
    no ``done`` is running or was cut off: it is left out and named (bare curves, without ``config.json``, count).
    """
    curves: dict[str, dict[str, dict[int, np.ndarray]]] = {}
    unfinished = []
    for csv_path in sorted(Path(results).glob("*/*/seed_*/evaluations.csv")):
        if (csv_path.parent / "config.json").is_file() and not is_finished(csv_path.parent):
            unfinished.append(str(csv_path.parent.relative_to(results)))  # running, or cut off: not a result yet
            continue
        env, method, seed = csv_path.parts[-4], csv_path.parts[-3], int(csv_path.parts[-2].split("_")[1])
        rows = read_evaluations(csv_path)
        if rows:
            curves.setdefault(env, {}).setdefault(method, {})[seed] = np.array(
                [(row.get("env_steps", row["timesteps"]), row["success_rate"]) for row in rows]
            )
    if unfinished:
        print(f"left out {len(unfinished)} unfinished run(s) (config.json, no done): {', '.join(unfinished)}")
    if not curves:
        raise FileNotFoundError(f"No finished <env>/<method>/seed_<n>/evaluations.csv under {results}.")
    return curves


def aligned_scores(runs: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The steps every seed was evaluated at and the scores there: ``(steps,)`` and ``(seeds, steps)``.

    Rows are matched by their step, not by their position, so a seed with a missing or extra evaluation neither
    shifts the others nor is drawn at the wrong step.
    """
    common = sorted(set.intersection(*(set(curve[:, 0].tolist()) for curve in runs.values())))
    steps = np.array(common)
    scores = np.stack([[dict(curve.tolist())[s] for s in common] for curve in runs.values()]).reshape(len(runs), len(common))
    return steps, scores


def interval_estimates(scores: np.ndarray, reps: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Mean over seeds and its 95% stratified-bootstrap interval, per step: scores ``(seeds, steps)`` ->
    ``(steps,)``, ``(2, steps)``."""
    from rliable import library as rly

    estimates, intervals = rly.get_interval_estimates(
        {"x": scores[:, None, :]}, lambda s: s[:, 0, :].mean(axis=0), reps=reps, confidence_interval_size=0.95
    )
    return estimates["x"], intervals["x"]


def final_scores(curves: dict, method: str, envs: Sequence[str]) -> np.ndarray:
    """The last evaluation's success rate of ``method`` per seed and task: ``(seeds, tasks)``, seeds in order and cut
    to the fewest any task has (rliable's bootstrap needs a full table)."""
    n_seeds = min(len(curves[env][method]) for env in envs)
    return np.array([[sorted(curves[env][method].items())[s][1][-1, 1] for env in envs] for s in range(n_seeds)])


def final_by_task(curves: dict, reps: int = 2000) -> dict[str, dict[str, dict[str, Any]]]:
    """Final success per task and method: mean over seeds, its 95% bootstrap interval, the seeds and the last step."""
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for env, per_method in sorted(curves.items()):
        for method, runs in sorted(per_method.items()):
            scores = final_scores(curves, method, [env])
            mean, interval = interval_estimates(scores, reps)
            table.setdefault(env, {})[method] = {
                "mean": float(mean[0]), "ci": interval[:, 0].tolist(), "seeds": len(runs),
                "env_steps": int(max(curve[-1, 0] for curve in runs.values())),
            }  # fmt: skip
    return table


def final_aggregates(curves: dict, reps: int = 2000) -> dict[str, Any]:
    """IQM and mean of the final success rate per method, with 95% stratified-bootstrap intervals, over the tasks
    every method ran (``tasks``), and rliable's probability that BOOS improves on each other method there."""
    from rliable import library as rly
    from rliable import metrics

    methods = sorted({m for per_env in curves.values() for m in per_env})
    common = sorted(env for env in curves if all(m in curves[env] for m in methods))
    if not common:
        return {"tasks": [], "methods": {}, "probability_of_improvement": {}}
    score_dict = {method: final_scores(curves, method, common) for method in methods}
    aggregate = lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])  # noqa: E731
    estimates, intervals = rly.get_interval_estimates(score_dict, aggregate, reps=reps)
    improvement = {}
    if "boos" in methods:
        for other in (m for m in methods if m != "boos"):
            n = min(len(score_dict["boos"]), len(score_dict[other]))  # paired bootstrap: as many seeds each
            pair = {f"boos,{other}": (score_dict["boos"][:n], score_dict[other][:n])}
            value, interval = rly.get_interval_estimates(pair, metrics.probability_of_improvement, reps=reps)
            improvement[other] = {"p": float(value[f"boos,{other}"]), "ci": interval[f"boos,{other}"][:, 0].tolist()}
    return {
        "tasks": common,
        "methods": {
            m: {"iqm": float(estimates[m][0]), "iqm_ci": intervals[m][:, 0].tolist(),
                "mean": float(estimates[m][1]), "mean_ci": intervals[m][:, 1].tolist(), "seeds": len(score_dict[m])}
            for m in methods
        },
        "probability_of_improvement": improvement,
    }  # fmt: skip


def plot_results(results: str | Path, out: str | Path | None = None, reps: int = 2000) -> list[Path]:
    """Draw ``figure1.png`` and ``figure1.pdf`` (and ``aggregates.json``) for a results folder; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = collect_curves(results)
    out = Path(out) if out is not None else Path(results) / "figure1"
    out.parent.mkdir(parents=True, exist_ok=True)
    envs = sorted(curves)
    columns = min(len(envs), 3)
    rows = -(-len(envs) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False)
    # A panel with BC alone (one evaluation) spans the longest run of the figure.
    longest = max(c[-1, 0] for per_env in curves.values() for runs in per_env.values() for c in runs.values())
    for axis, env in zip(axes.flat, envs):
        x_max = max(c[-1, 0] for runs in curves[env].values() for c in runs.values()) or longest
        for method, runs in sorted(curves[env].items(), key=lambda kv: _method_order(kv[0])):
            steps, scores = aligned_scores(runs)
            n_steps = len(steps)
            if n_steps == 0:
                raise ValueError(f"The seeds of {method} on {env} share no evaluation step: {sorted(runs)}.")
            mean, interval = interval_estimates(scores, reps)
            label = f"{METHOD_LABELS.get(method, method)} ({len(runs)} seed{'' if len(runs) == 1 else 's'})"
            if n_steps == 1:  # BC only is evaluated once: a flat line over the run length
                steps, mean, interval = np.array([0, x_max]), np.repeat(mean, 2), np.repeat(interval, 2, axis=1)
            color = f"C{_method_order(method) % 10}"  # one colour per method in every panel
            axis.plot(steps, mean, label=label, color=color, linestyle="--" if n_steps == 1 else "-")
            axis.fill_between(steps, interval[0], interval[1], color=color, alpha=0.2)
        axis.set_title(env.replace("BOOS_", "").replace("-v0", ""))
        axis.set_xlabel("environment steps")
        axis.set_ylim(-0.02, 1.02)
        axis.grid(alpha=0.3)
        axis.legend(loc="best", fontsize=7)
    for axis in axes.flat[len(envs) :]:
        axis.set_visible(False)
    for row in axes:
        row[0].set_ylabel("success rate")
    figure.tight_layout()
    paths = [out.with_suffix(".png"), out.with_suffix(".pdf")]
    for path in paths:
        figure.savefig(path, dpi=150)
    plt.close(figure)
    aggregates = out.with_name("aggregates.json")
    summary = {**final_aggregates(curves, reps), "final_by_task": final_by_task(curves, reps), "compute": compute(results)}
    aggregates.write_text(json.dumps(summary, indent=2))
    table = out.with_name("final_success.md")
    table.write_text(final_success_table(summary))
    return [*paths, aggregates, table]


def _method_order(method: str) -> int:
    return list(METHOD_LABELS).index(method) if method in METHOD_LABELS else len(METHOD_LABELS)


def _percent_cell(cell: dict[str, Any]) -> str:
    low, high = cell["ci"]
    return f"{100 * cell['mean']:.0f}% [{100 * low:.0f}, {100 * high:.0f}] ({cell['seeds']})"


def compute(results: str | Path) -> dict[str, Any]:
    """Wall time of the runs that recorded it (``timing.json``): per method the runs and mean minutes per run, and the
    total in hours (runs resumed after a stop count their last segment only, and are listed)."""
    per_method: dict[str, list[float]] = {}
    resumed = []
    for path in sorted(Path(results).glob("*/*/seed_*/timing.json")):
        timing = json.loads(path.read_text())
        per_method.setdefault(path.parts[-3], []).append(float(timing["wall_seconds"]))
        if timing.get("resumed"):
            resumed.append(str(path.parent.relative_to(results)))
    return {
        "methods": {
            m: {"runs": len(w), "minutes_per_run": round(sum(w) / len(w) / 60, 1)} for m, w in sorted(per_method.items())
        },
        "total_hours": round(sum(sum(w) for w in per_method.values()) / 3600, 2),
        "resumed": resumed,
    }


def final_success_table(summary: dict[str, Any]) -> str:
    """A Markdown table of ``aggregates.json``'s final success: a row per task, a column per method, in percent with
    the 95% interval and the number of seeds."""
    by_task = summary["final_by_task"]
    methods = sorted({m for cells in by_task.values() for m in cells}, key=_method_order)
    lines = ["| task | env steps | " + " | ".join(METHOD_LABELS.get(m, m) for m in methods) + " |",
             "| --- | ---: | " + " | ".join("---:" for _ in methods) + " |"]  # fmt: skip
    for env, cells in by_task.items():
        steps = max(cell["env_steps"] for cell in cells.values())
        row = [_percent_cell(cells[m]) if m in cells else "–" for m in methods]
        lines.append(f"| {env.replace('BOOS_', '').replace('-v0', '')} | {steps:,} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"
