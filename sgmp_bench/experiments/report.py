"""`python -m sgmp_bench report RUN_DIR`: a self-contained HTML report (and a Markdown twin).

Reads what a `run` or `transfer` wrote into RUN_DIR and adds, under RUN_DIR/report/:
  learning curves (mean over seeds with 95% bootstrap intervals), transfer heatmaps per agent
  (train backend x variant rows, eval backend columns), success versus episode length, success
  per object split and per category, critic maps of HACMan++ (object and background points
  coloured by Q for each primitive, at a chosen step of a rollout, as the paper's heatmap
  figure), and a short GIF per agent filmed from one camera (segmentation colours shaded by
  depth: the backends render depth and segmentation only).
The HTML embeds every image (base64), so the one file can be mailed or archived.
"""

from __future__ import annotations

import base64
import html
import re
from collections import Counter
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from sgmp_bench import registry
from sgmp_bench.experiments.rundir import (
    EPISODE,
    LEARNING_CURVES,
    SUMMARY,
    TRANSFER,
    RunError,
    guarded_write,
    read_csv,
    read_curve,
    read_json,
    read_jsonl,
    write_text_atomic,
)
from sgmp_bench.experiments.stats import (
    bootstrap_ci,
    iqm,
    probability_of_improvement,
    probability_of_improvement_ci,
    stratified_bootstrap_ci,
    wilson_interval,
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _say(what: str) -> None:
    """The report's progress, on stderr: its slow parts simulate episodes."""
    import sys

    print(f"report: {what} ...", file=sys.stderr, flush=True)


def _savefig(fig, dst: Path, **kw: Any) -> None:
    """A figure as PNG, written atomically: a full disk leaves the previous file whole."""
    guarded_write(dst, lambda tmp: fig.savefig(tmp, format="png", dpi=110, **kw))


def _rewrite(run: Path) -> str:
    """How to have a run's summaries rewritten from its evaluation logs (eval/*.jsonl)."""
    command = "transfer" if (run / "transfer.json").exists() else "run"
    return f"rewrite it with `sgmp-bench {command} --resume {run}`"


def _records(run: Path) -> list[dict[str, Any]]:
    """episodes.jsonl (written whole: a torn last line is from an older version and left out)."""
    fix = f"delete the line and report again, or {_rewrite(run)}"
    return read_jsonl(run / "episodes.jsonl", EPISODE, rewrite=False, fix=fix)


# ---- escaping: every string from a run folder reaches HTML or Markdown through these ---------
def _h(x: Any) -> str:
    """Text for HTML content and quoted attributes."""
    return html.escape(str(x), quote=True)


_MD_SPECIAL = "\\`*_[]()#|!~"


def _m(x: Any) -> str:
    """Text for Markdown: Markdown's syntax characters backslash-escaped, so that it cannot open
    a link, an image or a table cell, then HTML-escaped (Markdown passes raw HTML through)."""
    out = str(x)
    for ch in _MD_SPECIAL:
        out = out.replace(ch, "\\" + ch)
    return html.escape(out, quote=False).replace("\n", " ")


def _fence(text: str) -> str:
    """A Markdown code fence longer than any run of backticks in `text`."""
    longest = max((len(r) for r in re.findall("`+", text)), default=0)
    return "`" * max(3, longest + 1)


# ---- figures ---------------------------------------------------------------------------------
def learning_curves(run: Path, out: Path) -> Path | None:
    path = run / "learning_curves.csv"
    if not path.exists():
        return None
    rows = read_csv(path, "learning curves", LEARNING_CURVES, _rewrite(run))
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key in zip(axes, ("success_rate", "mean_return"), strict=True):
        for agent in dict.fromkeys(r["agent"] for r in rows):
            steps = sorted({int(r["step"]) for r in rows if r["agent"] == agent})
            vals = [
                [float(r[key]) for r in rows if r["agent"] == agent and int(r["step"]) == s]
                for s in steps
            ]
            ci = [bootstrap_ci(v) for v in vals]
            ax.plot(steps, [np.mean(v) for v in vals], marker="o", ms=3, label=agent)
            ax.fill_between(steps, [c[0] for c in ci], [c[1] for c in ci], alpha=0.2)
        ax.set(xlabel="environment steps", ylabel=key.replace("_", " "))
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    dst = out / "learning_curves.png"
    _savefig(fig, dst)
    plt.close(fig)
    return dst


def trial_curve(curve_csv: Path, dst: Path, title: str) -> Path:
    """One training trial's held-out success (curve.csv) with its Wilson 95% band."""
    rows = read_curve(curve_csv)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2))
    x = [r["step"] for r in rows]
    ax.plot(x, [r["success_rate"] for r in rows], marker="o")
    ax.fill_between(x, [r["ci_lo"] for r in rows], [r["ci_hi"] for r in rows], alpha=0.25)
    ax.set(xlabel="environment steps", ylabel="success rate", ylim=(-0.02, 1.02), title=title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _savefig(fig, dst)
    plt.close(fig)
    return dst


def transfer_heatmaps(t: dict[str, Any], out: Path) -> Path | None:
    matrix = t.get("matrix") or {}
    if not matrix:
        return None
    plt = _plt()
    pols = list(matrix)
    fig, axes = plt.subplots(1, len(pols), figsize=(3.6 * len(pols), 2.8), squeeze=False)
    fig.subplots_adjust(wspace=0.08)
    for ax, pol in zip(axes[0], pols, strict=True):
        rows, data, labels = [], [], []
        evals = None
        for v, by_tb in matrix[pol].items():
            for tb, row in by_tb.items():
                evals = evals or list(row)
                rows.append(f"{tb}\n{v}")
                data.append([row[b]["success_rate"] for b in evals])
                labels.append(
                    [
                        f"{row[b]['success_rate']:.2f}\n[{row[b]['success_ci95'][0]:.2f},"
                        f"{row[b]['success_ci95'][1]:.2f}]"
                        for b in evals
                    ]
                )
        im = ax.imshow(np.array(data), vmin=0, vmax=1, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(evals)), evals, fontsize=8)
        ax.set_yticks(range(len(rows)), rows if ax is axes[0][0] else [], fontsize=7)
        for i, lab_row in enumerate(labels):
            for j, lab in enumerate(lab_row):
                color = "black" if data[i][j] > 0.6 else "white"
                ax.text(j, i, lab, ha="center", va="center", fontsize=6.5, color=color)
        ax.set_title(pol, fontsize=9)
        ax.set_xlabel("evaluated on", fontsize=8)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="success rate")
    dst = out / "transfer_heatmaps.png"
    _savefig(fig, dst, bbox_inches="tight")
    plt.close(fig)
    return dst


def success_vs_length(t: dict[str, Any], out: Path) -> Path | None:
    cells = [c for c in t.get("cells", []) if c.get("success_at")]
    if not cells:
        return None
    plt = _plt()
    evals = list(dict.fromkeys(c["eval_backend"] for c in cells))
    fig, axes = plt.subplots(1, len(evals), figsize=(3.6 * len(evals), 3), squeeze=False)
    for ax, be in zip(axes[0], evals, strict=True):
        for c in cells:
            if c["eval_backend"] != be or c["split"] != cells[0]["split"]:
                continue
            lengths = sorted(int(n) for n in c["success_at"])
            rates = [c["success_at"][str(n)]["success_rate"] for n in lengths]
            label = c["policy"] + (
                f" ({c['train_backend']}, {c['variant']})" if c["train_backend"] else ""
            )
            ax.plot(lengths, rates, marker="o", label=label)
        ax.set(title=f"evaluated on {be}", xlabel="episode length (steps)", ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate")
    axes[0][-1].legend(fontsize=6)
    fig.tight_layout()
    dst = out / "success_vs_length.png"
    _savefig(fig, dst)
    plt.close(fig)
    return dst


def _label(r: dict[str, Any]) -> str:
    if r.get("train_backend"):
        return f"{r['policy']} ({r['train_backend']}, {r.get('variant') or '-'})"
    return r["policy"]


def per_group_bars(records: list[dict[str, Any]], key: str, out: Path) -> Path | None:
    groups = sorted({r.get(key) for r in records} - {None})
    if len(groups) < 1 or all(g is None for g in groups):
        return None
    plt = _plt()
    labels = list(dict.fromkeys(_label(r) for r in records))
    width = 0.8 / max(1, len(labels))
    fig, ax = plt.subplots(figsize=(max(5, 0.9 * len(groups) * max(1, len(labels)) ** 0.5), 3))
    for j, lab in enumerate(labels):
        rates, err = [], [[], []]
        for g in groups:
            rs = [r for r in records if _label(r) == lab and r.get(key) == g]
            s, n = sum(r["success"] for r in rs), len(rs)
            lo, hi = wilson_interval(s, n)
            p = s / n if n else 0.0
            rates.append(p)
            err[0].append(max(0.0, p - lo))
            err[1].append(max(0.0, hi - p))
        x = np.arange(len(groups)) + j * width
        ax.bar(x, rates, width, yerr=err, capsize=2, label=lab)
    ax.set_xticks(np.arange(len(groups)) + width * (len(labels) - 1) / 2, groups, fontsize=7)
    ax.set(ylabel="success rate", ylim=(0, 1.05), title=f"success per {key}")
    ax.legend(fontsize=6)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    dst = out / f"success_per_{key}.png"
    _savefig(fig, dst)
    plt.close(fig)
    return dst


# ---- critic maps and rollouts ----------------------------------------------------------------
def _trained_runs(run: Path) -> list[tuple[str, Path, int]]:
    """(label, training run folder, seed) of every finished HACMan++ ... trial in the run."""
    out = []
    for done in sorted((run / "train").glob("**/done.json")):
        folder = done.parent
        parts = folder.relative_to(run / "train").parts
        seed = int(parts[-1].removeprefix("seed"))
        out.append(("/".join(parts[:-1]), folder, seed))
    return out


def _suite(run: Path):
    from sgmp_bench.experiments.suite import load_suite

    return load_suite(run / "suite.yaml")


def _agent_for(suite, label: str, folder: Path, seed: int):
    from sgmp_bench.experiments.training import load_trained

    name = label.split("/")[0]
    n = suite.observation.n_object_points + suite.observation.n_background_points
    return load_trained(name, folder, n, dict(suite.agent_options.get(name, {})), seed, "cpu")


def critic_maps(run: Path, out: Path, step: int = 0) -> list[Path]:
    """For each trained HACMan++ (first seed per label): Q of every admissible primitive on the
    points of the observation `step` steps into an episode, seen from above."""
    from policies.common import pair_mask
    from sgmp_bench.experiments.pipeline import suite_env
    from sgmp_bench.primitives import PRIMITIVE_NAMES, PRIMITIVES

    GROUNDING = [p.grounding for p in PRIMITIVES]  # noqa: N806

    suite = _suite(run)
    seen, paths = set(), []
    plt = _plt()
    for label, folder, seed in _trained_runs(run):
        if not label.startswith("hacman_pp") or label in seen:
            continue
        seen.add(label)
        agent = _agent_for(suite, label, folder, seed)
        backend = label.split("/")[1] if "/" in label else suite.train.backend
        env = suite_env(suite, backend)
        try:
            obs, _ = env.reset(seed=suite.seed)
            for _ in range(step):
                obs, _, term, trunc, _ = env.step(agent.act(obs, explore=False)[0])
                if term or trunc:
                    break
            q, _, ob = agent.critic_map(obs)
            mask = pair_mask(ob)[0].cpu().numpy()
            q = q.cpu().numpy()
        finally:
            env.close()
        pts = obs["points"]
        ks = [k for k in range(q.shape[1]) if mask[:, k].any()]
        fig, axes = plt.subplots(1, len(ks), figsize=(3.4 * len(ks), 3.2), squeeze=False)
        for ax, k in zip(axes[0], ks, strict=True):
            ok = mask[:, k]
            ax.scatter(pts[~ok, 0], pts[~ok, 1], s=4, c="lightgrey")
            sc = ax.scatter(pts[ok, 0], pts[ok, 1], s=9, c=q[ok, k], cmap="jet")
            best = np.flatnonzero(ok)[np.argmax(q[ok, k])]
            ax.scatter(pts[best, 0], pts[best, 1], s=80, marker="*", c="k")
            fig.colorbar(sc, ax=ax, shrink=0.8)
            ax.set(title=f"{PRIMITIVE_NAMES[k]}: Q", aspect="equal")
            if GROUNDING[k] == "object":  # zoom onto the object
                lo, hi = pts[ok, :2].min(0) - 0.04, pts[ok, :2].max(0) + 0.04
                ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]))
            ax.tick_params(labelsize=6)
        fig.suptitle(f"{label} seed {seed}, step {step} (top view; star = argmax)", fontsize=9)
        fig.tight_layout()
        dst = out / f"critic_map_{label.replace('/', '_')}.png"
        _savefig(fig, dst)
        plt.close(fig)
        paths.append(dst)
    return paths


def engines_side_by_side(run: Path, out: Path) -> Path | None:
    """The first evaluation episode's start on each of the suite's engines, side by side (the
    viewer camera, lit; one figure): the same scene on every engine. None for one engine."""
    from sgmp_bench.experiments.pipeline import evaluation_seeds, suite_env

    suite = _suite(run)
    if len(suite.backends) < 2:
        return None
    seed = evaluation_seeds(suite)[0]
    frames = []
    for backend in suite.backends:
        env = suite_env(suite, backend, render_mode="rgb_array")
        try:
            env.reset(seed=seed)
            frames.append(env.render())
        finally:
            env.close()
    plt = _plt()
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 3.4))
    for ax, backend, frame in zip(axes, suite.backends, frames, strict=True):
        ax.imshow(frame)
        ax.set_title(f"{backend}: {suite.entries[0].name}, seed {seed}", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    dst = out / "engines.png"
    _savefig(fig, dst)
    plt.close(fig)
    return dst


def rollout_gifs(run: Path, out: Path, every: int = 6, max_frames: int = 80) -> dict[Path, str]:
    """One episode per policy (trained agents: first seed per label) filmed through
    `env.render()` (the viewer camera, goal marked), on the suite's first backend:
    {GIF: caption (policy, engine, seed, outcome)}."""
    from PIL import Image

    from sgmp_bench.experiments.pipeline import suite_env
    from sgmp_bench.experiments.training import AgentPolicy

    suite = _suite(run)
    policies: list[tuple[str, Any]] = []
    seen = set()
    for label, folder, seed in _trained_runs(run):
        if label not in seen:
            seen.add(label)
            policies.append((label, AgentPolicy(_agent_for(suite, label, folder, seed))))
    for p in suite.policies:
        if not registry.is_learning(p):
            policies.append((p, registry.resolve("policy", p)(seed=suite.seed)))
    gifs: dict[Path, str] = {}
    backend = suite.backends[0]
    for label, pol in policies:
        env = suite_env(suite, backend, render_mode="rgb_array")
        frames: list[np.ndarray] = []

        def film(env=env, frames=frames, tick=[0]) -> None:  # noqa: B006 - a per-rollout counter
            tick[0] += 1
            if tick[0] % every == 0 and len(frames) < max_frames:
                frames.append(env.render())

        ret, info = 0.0, {"success": False}
        try:
            obs, _ = env.reset(seed=suite.seed)
            pol.reset(suite.seed)
            frames.append(env.render())
            done = False
            while not done:
                env.executor.frame_hook = film
                obs, reward, term, trunc, info = env.step(pol.act(obs, env))
                ret += float(reward)
                frames.append(env.render())
                done = term or trunc
        finally:
            env.close()
        dst = out / f"rollout_{label.replace('/', '_')}.gif"
        imgs = [Image.fromarray(f) for f in frames]
        guarded_write(
            dst,
            lambda tmp, imgs=imgs: imgs[0].save(
                tmp, format="GIF", save_all=True, append_images=imgs[1:], duration=100, loop=0
            ),
        )
        outcome = "success" if info.get("success") else "failure"
        gifs[dst] = f"{label} on {backend}, episode seed {suite.seed}: {outcome}, return {ret:.2f}"
    return gifs


# ---- the document ----------------------------------------------------------------------------
def run_rates(records: list[dict[str, Any]]) -> dict[tuple, dict[str, list[float]]]:
    """{(policy, trained on, engine): {task: success rate of each run}}, a run being one trained
    seed on one task, or the one run of a fixed policy (the unit of rliable's statistics)."""
    runs: dict[tuple, dict[str, dict[Any, list[float]]]] = {}
    for r in records:
        pol = r["policy"] + (f" ({r['variant']})" if r.get("variant") else "")
        key = (pol, r.get("train_backend") or "-", r["backend"])
        task = r.get("task", "-")  # transfer runs have one task and do not name it per episode
        seeds = runs.setdefault(key, {}).setdefault(task, {})
        seeds.setdefault(r.get("train_seed"), []).append(float(r["success"]))
    return {
        key: {task: [float(np.mean(v)) for v in seeds.values()] for task, seeds in by_task.items()}
        for key, by_task in runs.items()
    }


MIN_RUNS = 3  # fewer runs a side: no run-level statistics (IQM, P(improvement))


def episode_counts(records: list[dict[str, Any]]) -> dict[tuple, tuple[int, int]]:
    """(successes, episodes) per (policy, trained on, engine), over every task and seed."""
    out: dict[tuple, list[int]] = {}
    for r in records:
        pol = r["policy"] + (f" ({r['variant']})" if r.get("variant") else "")
        c = out.setdefault((pol, r.get("train_backend") or "-", r["backend"]), [0, 0])
        c[0] += bool(r["success"])
        c[1] += 1
    return {k: (v[0], v[1]) for k, v in out.items()}


def aggregate_rows(records: list[dict[str, Any]]) -> list[list[Any]]:
    """Per (policy, trained on, engine): IQM and mean of the per-run success rates over every
    task and training seed, each with a stratified-bootstrap 95% interval (rliable's
    recommendation); with fewer than MIN_RUNS runs, no IQM and the mean's interval over the
    episodes (Wilson), as a bootstrap over one or two runs says nothing of the spread."""
    rows = []
    counts = episode_counts(records)
    for (pol, tb, be), by_task in run_rates(records).items():
        per_task = list(by_task.values())
        pooled = [x for t in per_task for x in t]
        runs = f"{len(pooled)} ({len(per_task)} task{'s' * (len(per_task) > 1)})"
        if len(pooled) < MIN_RUNS:
            wins, n = counts[(pol, tb, be)]
            lo, hi = wilson_interval(wins, n)
            rows.append([pol, tb, be, runs, "-", f"{wins / n:.2f} [{lo:.2f}, {hi:.2f}] ({n} ep.)"])
            continue
        lo, hi = stratified_bootstrap_ci(per_task)
        mlo, mhi = stratified_bootstrap_ci(per_task, stat=np.mean)
        rows.append(
            [
                pol,
                tb,
                be,
                runs,
                f"{iqm(pooled):.2f} [{lo:.2f}, {hi:.2f}]",
                f"{np.mean(pooled):.2f} [{mlo:.2f}, {mhi:.2f}]",
            ]
        )
    return rows


def improvement_rows(records: list[dict[str, Any]]) -> list[list[Any]]:
    """Per engine (and engine trained on), for every pair of policies: the probability that a
    run of the first beats a run of the second (rliable's probability of improvement over the
    per-run success rates, tasks averaged) with its stratified-bootstrap 95% interval."""
    runs: dict[tuple, dict[str, dict[str, list[float]]]] = {}
    counts = episode_counts(records)
    for (pol, tb, be), by_task in run_rates(records).items():
        runs.setdefault((be, tb), {})[pol] = by_task
    rows = []
    for (be, tb), by_pol in runs.items():
        names = sorted(by_pol)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                tasks = sorted(set(by_pol[a]) & set(by_pol[b]))
                if not tasks:
                    continue
                xa = [by_pol[a][t] for t in tasks]
                xb = [by_pol[b][t] for t in tasks]
                n = sum(map(len, xa)), sum(map(len, xb))
                if min(n) < MIN_RUNS:  # the episodes' difference instead, with its interval
                    cell = "- " + _episode_difference(counts[(a, tb, be)], counts[(b, tb, be)])
                else:
                    p = probability_of_improvement(xa, xb)
                    lo, hi = probability_of_improvement_ci(xa, xb, n_boot=500)
                    cell = f"{p:.2f} [{lo:.2f}, {hi:.2f}]"
                rows.append([be, tb, f"{a} > {b}", cell, f"{n[0]} vs {n[1]}"])
    return rows


def _episode_difference(a: tuple[int, int], b: tuple[int, int]) -> str:
    """'(episodes: a - b = d [lo, hi])': the difference of two success rates over their
    episodes, with its 95% Wald interval (unpaired)."""
    pa, pb = a[0] / a[1], b[0] / b[1]
    half = 1.959964 * np.sqrt(pa * (1 - pa) / a[1] + pb * (1 - pb) / b[1])
    d = pa - pb
    return f"(episodes: {d:+.2f} [{d - half:+.2f}, {d + half:+.2f}])"


def _b64(path: Path) -> str:
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode()


def _figure(path: Path, caption: str | None = None) -> str:
    """An embedded image with `caption`, or its name, below it (rollout GIFs shown at twice
    their size)."""
    cls = ' class="gif"' if path.suffix == ".gif" else ""
    name = caption or path.stem.removeprefix("rollout_").replace("_", " ")
    return (
        f'<figure{cls}><img{cls} src="{_b64(path)}" alt="{_h(path.name)}">'
        f"<figcaption>{_h(name)}</figcaption></figure>\n"
    )


def _table(headers: list[str], rows: list[list[Any]]) -> tuple[str, str]:
    h = "<table><tr>" + "".join(f"<th>{_h(x)}</th>" for x in headers) + "</tr>"
    for r in rows:
        h += "<tr>" + "".join(f"<td>{_h(x)}</td>" for x in r) + "</tr>"
    h += "</table>"
    md = "| " + " | ".join(_m(x) for x in headers) + " |\n|" + "---|" * len(headers) + "\n"
    md += "".join("| " + " | ".join(_m(x) for x in r) + " |\n" for r in rows)
    return h, md


def _fmt(rate: float, ci: list[float]) -> str:
    return f"{rate:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"


def _check_complete(run: Path, summary: dict, records: list[dict[str, Any]]) -> None:
    """A RunError when episodes.jsonl holds other episode counts than summary.json says it
    scored (a file cut short or edited): a report of part of a run would read as the whole."""
    have = Counter(
        (r.get("task"), r["backend"], r["policy"], r.get("train_backend")) for r in records
    )
    rows = summary.get("results", [])
    want = {
        (r.get("task"), r["backend"], r["policy"], r.get("train_backend")): r["episodes"]
        for r in rows
    }
    off = [(k, have.get(k, 0), n) for k, n in want.items() if have.get(k, 0) != n]
    if off:
        (task, backend, policy, _), got, n = off[0]
        raise RunError(
            f"{run / 'episodes.jsonl'} holds {sum(have.values())} episodes where summary.json "
            f"counts {sum(want.values())} ({policy} on {task}/{backend}: {got} of {n}, and "
            f"{len(off) - 1} more cells); run `sgmp-bench run --resume {run}` to write it again"
        )


def write_report(run: Path, critic_step: int = 0, gifs: bool = True) -> Path:
    run = Path(run)
    if not (run / "suite.yaml").exists():
        raise FileNotFoundError(f"{run} has no suite.yaml: give a folder written by run/transfer")
    if not (run / "summary.json").exists() and not (run / "transfer.json").exists():
        raise RunError(
            f"{run} has no summary.json: the run has not finished (or is still running); "
            f"finish it with `sgmp-bench run --resume {run}`, then report it"
        )
    out = run / "report"
    out.mkdir(exist_ok=True)
    suite = _suite(run)
    t, s = ({}, {})
    if (run / "transfer.json").exists():
        t = read_json(run / "transfer.json", "transfer summary", TRANSFER, _rewrite(run))
    if (run / "summary.json").exists():
        s = read_json(run / "summary.json", "run summary", SUMMARY, _rewrite(run))
    records = _records(run)
    _check_complete(run, s, records)
    _say(f"tables and figures of {len(records)} episodes")
    sections: list[tuple[str, str, str, list[Path]]] = []  # title, html text, md text, images

    meta = t.get("machine") or s.get("machine") or {}
    resolved = (run / "suite.yaml").read_text()

    def intro(esc, bold) -> str:
        text = (
            f"Suite {bold(esc(suite.name))}: {esc(suite.description)}. Task "
            f"{esc(', '.join(e.name for e in suite.entries))}; evaluated on "
            f"{esc(', '.join(suite.backends))}; {suite.episodes} episodes per cell. Machine: "
            f"{esc(meta.get('platform'))}, {esc(meta.get('cpu_count'))} CPUs."
        )
        if t.get("budget"):
            b = t["budget"]
            text += esc(
                f" Training budget: {b.get('train_steps')} steps per trial, seeds "
                f"{b.get('seeds')}, train backends {b.get('train_backends')}, variants "
                f"{b.get('variants')}."
            )
        pkgs = meta.get("packages") or {}
        if pkgs:
            text += esc(" Packages: " + ", ".join(f"{k} {v}" for k, v in pkgs.items()) + ".")
        if meta.get("python"):
            text += esc(f" Python {meta['python']}.")
        return text

    fence = _fence(resolved)
    sections.append(
        (
            "Run",
            intro(_h, lambda x: f"<b>{x}</b>")
            + f"<details><summary>resolved suite</summary><pre>{_h(resolved)}</pre></details>",
            intro(_m, lambda x: f"**{x}**")
            + f"\n\nResolved suite:\n\n{fence}yaml\n{resolved}{fence}",
            [],
        )
    )
    if s.get("results"):
        rows = [
            [
                r["task"],
                r["backend"],
                r["policy"],
                r.get("train_backend") or "-",
                _fmt(r["success_rate"], r["success_ci95"]),
                r["episodes"],
                f"{r['mean_return']:.2f}",
            ]
            for r in s["results"]
        ]
        h, md = _table(
            ["task", "backend", "policy", "trained on", "success [95% CI]", "episodes", "return"],
            rows,
        )
        sections.append(("Results", h, md, []))
    failed = [r for r in records if r.get("error")]
    if failed:
        h, md = _table(
            ["task", "engine", "policy", "trained on", "episode seed", "cause"],
            [
                [
                    r.get("task"),
                    r.get("backend"),
                    r.get("policy"),
                    r.get("train_backend") or "-",
                    r.get("seed"),
                    str(r["error"])[:300],
                ]
                for r in failed
            ],
        )
        note = (
            f"<p>{len(failed)} of {len(records)} episodes ended in an engine fault and count "
            "as failures (the run went on); each with its seed, to replay it.</p>"
        )
        sections.append(("Simulation errors", note + h, md, []))
    if records:
        h, md = _table(
            ["policy", "trained on", "engine", "runs", "IQM [95% CI]", "mean [95% CI]"],
            aggregate_rows(records),
        )
        note = (
            "<p>Over tasks and training seeds, as rliable recommends: the interquartile mean "
            "of the per-run success rates, stratified-bootstrap 95% intervals (runs resampled "
            f"within each task). With fewer than {MIN_RUNS} runs in a cell there is no IQM, and "
            "the mean's interval is over its episodes (Wilson).</p>"
        )
        sections.append(("Aggregate over seeds and tasks", note + h, md, []))
        pairs = improvement_rows(records)
        if pairs:
            h, md = _table(
                ["engine", "trained on", "pair", "P(improvement) [95% CI]", "runs"], pairs
            )
            note = (
                "<p>The probability that a run of the first policy scores higher than a run of "
                "the second (ties count half; rliable's probability of improvement, over the "
                "per-run success rates, tasks averaged), stratified-bootstrap 95% intervals. "
                f"0.5: no difference. With fewer than {MIN_RUNS} runs a side it is not shown; "
                "the difference of the two success rates over their episodes stands in, with "
                "its 95% interval.</p>"
            )
            sections.append(("Probability of improvement", note + h, md, []))
    if t.get("matrix"):
        rows = []
        for pol, by_v in t["matrix"].items():
            for v, by_tb in by_v.items():
                for tb, row in by_tb.items():
                    gap = t["gap"].get(pol, {}).get(v, {}).get(tb)
                    rows.append(
                        [pol, v, tb]
                        + [_fmt(row[b]["success_rate"], row[b]["success_ci95"]) for b in row]
                        + ["-" if gap is None else f"{gap:+.2f}"]
                    )
        evals = list(next(iter(next(iter(t["matrix"].values())).values())).values())
        evals = list(next(iter(evals), {}).keys()) if evals else []
        h, md = _table(["policy", "variant", "trained on"] + evals + ["gap"], rows)
        rk = [
            [
                k,
                "-" if r["mean_kendall_tau"] is None else f"{r['mean_kendall_tau']:.2f}",
                "-"
                if r["mean_max_rank_violation"] is None
                else f"{r['mean_max_rank_violation']:.2f}",
                "; ".join(
                    f"{b}: {r.get('order_text', {}).get(b) or ' > '.join(o)}"
                    for b, o in r["order"].items()
                ),
            ]
            for k, r in t["ranking"].items()
        ]
        h2, md2 = _table(["variant/train", "Kendall tau", "mean max rank violation", "order"], rk)
        img = transfer_heatmaps(t, out)
        sections.append(
            ("Transfer matrix", h + "<p>Ranking agreement</p>" + h2, md + "\n" + md2, [img])
        )
        img = success_vs_length(t, out)
        if img:
            sections.append(("Success versus episode length", "", "", [img]))
    omitted: list[str] = []
    img = learning_curves(run, out)
    if img:
        sections.append(("Learning curves", "Mean over seeds, 95% bootstrap interval.", "", [img]))
    else:
        omitted.append("learning curves and critic maps: no agent was trained in this run")
    bars = [per_group_bars(records, k, out) for k in ("split", "category")]
    bars = [b for b in bars if b]
    if bars:
        sections.append(("Per split and category", "Wilson 95% intervals.", "", bars))
    if (run / "train").exists():
        _say("critic maps: one episode step per trained agent")
        maps = critic_maps(run, out, critic_step)
        if maps:
            text = (
                "Q of each primitive where it can be grounded (object primitives on object "
                "points, background primitives on background points); grey: not admissible."
            )
            sections.append((f"Critic maps (step {critic_step})", text, text, maps))
    if not t.get("matrix"):
        omitted.append("transfer matrix: this run is not a transfer run")
    captions: dict[Path, str] = {}
    if gifs:
        _say("the engines side by side")
        img = engines_side_by_side(run, out)
        if img:
            text = "The first evaluation episode's start on every engine (the viewer camera)."
            sections.append(("The engines side by side", text, text, [img]))
        _say(f"rollouts: one episode per policy on {suite.backends[0]} (--no-gifs skips them)")
        captions = rollout_gifs(run, out)
        text = f"One episode per policy on {suite.backends[0]}."
        sections.append(("Rollouts", text, "", list(captions)))
    else:
        omitted.append("rollouts: the report was written with --no-gifs")

    if omitted:
        text = "Not in this report: " + "; ".join(omitted) + "."
        sections.append(("Omitted sections", _h(text), _m(text), []))
    body, md = "", f"# sgmp_bench report: {_m(suite.name)}\n\n"
    for title, text, mdtext, imgs in sections:
        body += (
            f"<h2>{_h(title)}</h2>\n<p>{text}</p>\n"
            if "<table" not in text
            else (f"<h2>{_h(title)}</h2>\n{text}\n")
        )
        body += "".join(_figure(p, captions.get(p)) for p in imgs if p)
        md += f"## {_m(title)}\n\n{mdtext}\n\n"
        md += "".join(f"![{_m(p.name)}](<{quote(p.name)}>)\n" for p in imgs if p)
        md += "\n"
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;font-size:13px;margin:1em 0}"
        "td,th{border:1px solid #bbb;padding:3px 8px}th{background:#eee}"
        "img{max-width:100%;display:block;margin:0.5em 0}"
        "figure{margin:0.5em 0;display:inline-block;vertical-align:top}"
        "figcaption{font-size:12px;color:#555}"
        "img.gif{width:256px;image-rendering:pixelated}figure.gif{width:256px;margin-right:1em}"
    )
    page = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>sgmp_bench: "
        f"{_h(suite.name)}</title><style>{style}</style></head><body>"
        f"<h1>sgmp_bench report: {_h(suite.name)}</h1>{body}</body></html>"
    )
    write_text_atomic(out / "report.html", page)
    write_text_atomic(out / "report.md", md)
    return out / "report.html"
