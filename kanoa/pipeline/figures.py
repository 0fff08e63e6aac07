"""Figures: the Pareto front's pairwise projections and a plan's Gantt chart (matplotlib)."""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt

from kanoa.mdp import Evaluation, end_time_distribution
from kanoa.model import Mission
from kanoa.schedule import Plan

_NAMES = ("failure probability", "idle", "travel")


def pareto_figure(
    front: Sequence[tuple[float, float, float]],
    feasible: Sequence[tuple[float, float, float]],
    path: Path,
    title: str = "",
) -> None:
    """The three pairwise projections: the front in colour over every feasible point in grey."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), constrained_layout=True)
    for ax, (a, b) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        if feasible:
            ax.scatter(
                [p[a] for p in feasible],
                [p[b] for p in feasible],
                s=10,
                c="0.75",
                label="feasible",
                zorder=1,
            )
        if front:
            ax.scatter(
                [p[a] for p in front],
                [p[b] for p in front],
                s=40,
                c="tab:red",
                edgecolors="black",
                label="Pareto front",
                zorder=2,
            )
        ax.set_xlabel(_NAMES[a])
        ax.set_ylabel(_NAMES[b])
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:  # nothing evaluated (interrupted at once)
        axes[0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plan_figures(evaluation: Evaluation, mission: Mission, folder: Path, title: str) -> None:
    """A plan's figures in `folder`: gantt.png (with its windows) and, with recovery,
    end-time.png."""
    plan = evaluation.plan
    assert plan is not None
    windows = {i.id: i.window for i in mission.instances if i.window}
    gantt_figure(plan, folder / "gantt.png", set(mission.joint), windows=windows)
    if plan.recovery:
        end_time_figure(
            end_time_distribution(evaluation),
            folder / "end-time.png",
            f"{title}: end time of the mission (with recovery)",
        )


def end_time_figure(distribution: Sequence[tuple[int, float]], path: Path, title: str = "") -> None:
    """The distribution of the mission's end time: P(every robot done by t) against t."""
    fig, ax = plt.subplots(figsize=(7, 3.6), constrained_layout=True)
    ax.step([t for t, _ in distribution], [p for _, p in distribution], where="post")
    ax.set_xlabel("time t")
    ax.set_ylabel("P(mission done by t)")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(title or "end time of the mission")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def gantt_figure(
    plan: Plan,
    path: Path,
    joint: set[str],
    title: str = "",
    *,
    windows: Mapping[str, tuple[int, int]] | None = None,
    metadata: dict[str, str] | None = None,
    failed: Collection[tuple[str, int]] = (),
    replanned_at: int | None = None,
) -> None:
    """Per robot: travel, idle and task bars labelled by instance; joint tasks highlighted;
    behind each step with a time window (spec §7: instance -> (opens, closes)) the window.
    A replanned plan (spec §10): its failed attempts, (robot, step index), hatched, and a line
    at the replanning time. `metadata`: text written into the file (savefig's), e.g. which
    command drew it."""
    windows = windows or {}
    failed = set(failed)
    robots = [r for r, steps in plan.robots if steps]
    fig, ax = plt.subplots(figsize=(11, 0.7 * len(robots) + 1.6), constrained_layout=True)
    for y, (robot, steps) in enumerate(reversed(plan.robots)):
        # one bar per window on the robot's row (the instances of a mission task share one)
        shown = dict.fromkeys(windows[s.instance] for s in steps if s.instance in windows)
        for opens, closes in shown:
            ax.barh(
                y,
                closes - opens,
                left=opens,
                height=0.8,
                color="tab:green",
                alpha=0.15,
                edgecolor="tab:green",
                linewidth=1,
                zorder=0,
            )
        for k, s in enumerate(steps):
            if s.arrive > s.depart:
                ax.barh(
                    y, s.arrive - s.depart, left=s.depart, height=0.25, color="tab:gray", alpha=0.6
                )
            if s.start > s.arrive:
                ax.barh(y, s.start - s.arrive, left=s.arrive, height=0.25, color="gold")
            colour = "tab:orange" if s.instance in joint else "tab:blue"
            ax.barh(
                y,
                max(s.end - s.start, 0.15),
                left=s.start,
                height=0.6,
                color=colour,
                edgecolor="black",
                linewidth=0.5,
                hatch="xx" if (robot, k) in failed else None,
            )
            ax.text(
                s.start + (s.end - s.start) / 2,
                y,
                s.instance,
                ha="center",
                va="center",
                fontsize=7,
                color="white" if s.end - s.start >= 2 else "black",
            )
    if replanned_at is not None:
        ax.axvline(replanned_at, color="tab:red", linestyle="--", linewidth=1)
    ax.set_yticks(range(len(plan.robots)), [r for r, _ in reversed(plan.robots)])
    ax.set_xlabel("time")
    o = plan.objectives
    ax.set_title(
        title
        or f"{plan.problem}: failure {o.failure_probability:.4f}, idle "
        f"{o.idle:g}, travel {o.travel:g}"
    )
    kinds = [("tab:gray", 0.6, "travel"), ("gold", 1, "idle"), ("tab:blue", 1, "task")]
    kinds.append(("tab:orange", 1, "joint task"))
    if any(s.instance in windows for _, steps in plan.robots for s in steps):
        kinds.append(("tab:green", 0.3, "time window"))
    handles: list[Any] = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=a) for c, a, _ in kinds]
    labels = [label for _, _, label in kinds]
    if failed:
        handles.append(
            plt.Rectangle((0, 0), 1, 1, facecolor="white", edgecolor="black", hatch="xx")
        )
        labels.append("failed attempt")
    if replanned_at is not None:
        handles.append(plt.Line2D([0], [0], color="tab:red", linestyle="--"))
        labels.append(f"replanned at {replanned_at}")
    # below the axis label, with room made by the layout engine
    fig.legend(
        handles,
        labels,
        loc="outside lower center",
        ncol=len(labels),
        fontsize=8,
    )
    ax.grid(axis="x", alpha=0.3)
    fig.savefig(path, dpi=110, metadata=metadata)
    plt.close(fig)
