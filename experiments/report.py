"""RESULTS.md from the row JSONs: whether each of the paper's orderings holds (``tables.ORDERINGS``),
each table beside the paper's numbers, per-class rows, each row's largest confusions, rows not yet
measured as "not run", and a plot (mIoU per row with the seed spread) when matplotlib is there.

    python experiments/report.py            # regenerate experiments/RESULTS.md from results/
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from tables import NOTES, ORDERINGS, PAPER_CLASSES, TABLES, TITLES, Ordering, Row  # noqa: E402

from jpseg.evaluate import confusion_pairs  # noqa: E402
from jpseg.io.atomic import atomic_path, write_text  # noqa: E402

SHORT = tuple(
    "floor wall chair sofa table door cab bed desk toil sink wind pic bkshf curt show cntr fridg bath "
    "other".split()
)
PAIRS = 5  # confusion pairs shown per row


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def score(r: dict, key: str = "") -> float | None:
    """A row's mIoU over the classes its test rooms hold (``key``: ``_min`` / ``_max`` of the seeds);
    results written before that field existed give the benchmark's mIoU."""
    return r.get(f"miou_test_classes{key}", r[f"miou{key}"])


def load(budget_dir: Path) -> dict[tuple[str, str], dict]:
    """The rows measured under one budget, by (table, row key)."""
    rows = {}
    for p in sorted(budget_dir.glob("*/*.json")):
        if p.parent.name in TABLES:
            try:
                rows[(p.parent.name, p.stem)] = json.loads(p.read_text())
            except ValueError as exc:
                print(f"report.py: {p}: does not read as JSON ({exc}); shown as not run", file=sys.stderr)
    return rows


def _spread(values: list[float | None]) -> str:
    got = [v for v in values if v is not None]
    if not got:
        return "–"
    mean = sum(got) / len(got)
    return _pct(mean) if len(got) == 1 else f"{_pct(mean)} ({_pct(min(got))}–{_pct(max(got))})"


def _apart(lower: list[float] | None, higher: list[float] | None) -> str:
    """:func:`compare` of two rows' seed scores in one vertex group ("not run" when one has none)."""
    return compare((min(lower), max(lower)), (min(higher), max(higher))) if lower and higher else "not run"


def measured_runs(made: dict[str, dict]) -> dict[str, list]:
    """What an investigation was measured from: each row's seeds and their mIoUs (by ``table/row``)."""
    return {key: [[s["seed"], s["miou"]] for s in r["per_seed"]] for key, r in sorted(made.items())}


def _group_table(
    c: dict, table: str, head: str, extra: list[str], last: str, judge, results: dict[tuple[str, str], dict]
) -> list[str]:
    """An investigation's table: per vertex group its share, ``extra`` cells, every row's mIoU
    (mean and seed range) and ``judge``'s verdict (``judge(per-seed scores by row key, group)``);
    said to be out of date when the rows in ``results`` are not the runs it was measured from."""
    names = {row.key: row.name for row in TABLES[table] if row.key in c["rows"]}
    then = c.get("measured_from", {})
    now = measured_runs({k: results[tuple(k.split("/"))] for k in then if tuple(k.split("/")) in results})
    lines = (
        []
        if then and then == now
        else [
            "**Out of date**: measured from other runs of these rows than the table above holds; run the "
            "script again for numbers that match.",
            "",
        ]
    )
    lines += [
        f"| {head} | share | " + " | ".join([*extra[:1], *names.values()]) + f" | {last} |",
        "|" + " --- |" * (len(names) + 3 + bool(extra)),
    ]
    for i, (group, g) in enumerate(c["groups"].items()):
        per = {key: [v for v in c["rows"][key][group] if v is not None] for key in names}
        cells = [*extra[1 + i : 2 + i], *(_spread(per[k]) for k in names)]
        lines.append(f"| {group} | {_pct(g['share'])} % | " + " | ".join(cells) + f" | {judge(per, group)} |")
    return lines + [""]


def coverage_md(path: Path, results: dict[tuple[str, str], dict]) -> list[str]:
    """Table 1's rows per vertex group of the two view sets (``view_coverage.py``'s JSON), with
    whether synthetic poses beat SfM poses within each group by the orderings' rule."""
    if not path.exists():
        return []
    c = json.loads(path.read_text())

    def judge(per: dict, group: str) -> str:
        return _apart(per.get("ours-sfm"), per.get("ours-syn"))

    views = [
        f"{g['views_per_vertex']['sfm']:.1f}, {g['views_per_vertex']['synthetic']:.1f}"
        for g in c["groups"].values()
    ]
    return [
        "#### Synthetic against SfM poses, by the views that saw each vertex",
        "",
        f"Written by `python experiments/view_coverage.py`: the {c['scenes']} test rooms' vertices grouped "
        "by which "
        "view set saw them (the SfM views: the scan's trajectory; the synthetic: the greedy placement); "
        "mIoU over "
        "the classes each group holds, mean (min–max) of the seeds. A vertex no view saw has no image "
        "feature.",
        "",
        *_group_table(
            c,
            "table1",
            "vertices seen by",
            ["views / vertex (SfM, syn)", *views],
            "syn beats SfM",
            judge,
            results,
        ),
    ]


def image_md(path: Path, results: dict[tuple[str, str], dict]) -> list[str]:
    """Table 3's rows with normals per vertex group of the 2D network's verdict (``image_help.py``'s
    JSON), with whether image features beat geometry alone (both with the scene encoder) in each."""
    if not path.exists():
        return []
    c = json.loads(path.read_text())

    def judge(per: dict, group: str) -> str:
        return _apart(per.get("xyz+n+gc"), per.get("xyz+n+d+gc"))

    return [
        "#### Where image features pay: by what the 2D network alone said of each vertex",
        "",
        f"Written by `python experiments/image_help.py`: the {c['scenes']} test rooms' vertices grouped by "
        "whether "
        "the 2D network alone (Table 1's DeepLab row, the same SfM views and 2D network) labels them right "
        "or "
        "wrong, or no view saw them; mIoU over the classes each group holds, mean (min–max) of the seeds.",
        "",
        *_group_table(c, "table3", "vertices", [], "xyz + n + d + gc beats xyz + n + gc", judge, results),
    ]


def borders_md(path: Path, results: dict[tuple[str, str], dict]) -> list[str]:
    """Table 4's rows per distance to the nearest core border of the non-overlapping windows
    (``borders.py``'s JSON), with each seed's gain of the 0.45 m stride over 1.5 m."""
    if not path.exists():
        return []
    c = json.loads(path.read_text())

    def judge(per: dict, group: str) -> str:  # (the rows run the same models: seed i against seed i)
        wide, narrow = (c["rows"].get(key, {}).get(group, []) for key in ("stride-1.5", "stride-0.45"))
        pairs = [(a, b) for a, b in zip(wide, narrow, strict=False) if a is not None and b is not None]
        return ", ".join(f"{100 * (b - a):+.1f}" for a, b in pairs) or "–"

    return [
        "#### Where overlap pays: by the distance to the nearest window border",
        "",
        f"Written by `python experiments/borders.py`: the {c['scenes']} test rooms' vertices grouped by "
        "their "
        f"distance (x–y) to the nearest border of the {c['window']} m window cores that tile the room "
        "without "
        "overlap (the 1.5 m stride); mIoU over the classes each group holds, mean (min–max) of the seeds.",
        "",
        *_group_table(c, "table4", "distance to a border", [], "0.45 m − 1.5 m, per seed", judge, results),
    ]


def shares_md(path: Path, results: dict[tuple[str, str], dict]) -> list[str]:
    """Table 5's rows per vertex group of the nested view sets (``view_shares.py``'s JSON), with
    whether the joint network on every view beats it on the first 10 % and 50 % within each group."""
    if not path.exists():
        return []
    c = json.loads(path.read_text())

    def judge(per: dict, group: str) -> str:
        every = per.get("joint-100")
        return "; ".join(f"{share} %: {_apart(per.get(f'joint-{share}'), every)}" for share in (10, 50))

    views = [" / ".join(f"{v:.1f}" for v in g["views_per_vertex"].values()) for g in c["groups"].values()]
    shares = ", ".join(f"{label}: {n}" for label, n in c["view_counts"].items())
    return [
        "#### Where more views pay: by the smallest view set that saw each vertex",
        "",
        f"Written by `python experiments/view_shares.py`: the {c['scenes']} test rooms' vertices grouped by "
        "the "
        f"smallest share of the greedy view order that saw them (views per room: {shares}); mIoU over the "
        "classes each group holds, mean (min–max) of the seeds. A vertex no view of a set saw has no image "
        "feature in that set.",
        "",
        *_group_table(
            c,
            "table5",
            "vertices",
            [f"views / vertex ({' / '.join(c['view_counts'])})", *views],
            "Ours 100 % beats Ours 10 % / 50 %",
            judge,
            results,
        ),
    ]


def table_md(table: str, results: dict[tuple[str, str], dict]) -> list[str]:
    """One table's section: its rows beside the paper's, the per-class IoUs and the largest confusions."""
    extra = table == "table5"
    head = "| row | paper mIoU | mIoU (mean of seeds) | min–max | seeds | benchmark rule |" + (
        " views / scene | vertex coverage | paper coverage |" if extra else ""
    )
    time = table_time(table, results)
    lines = [
        f"### {TITLES[table]}",
        "",
        *([NOTES[table], ""] if table in NOTES else []),
        *([time, ""] if time else []),
        head,
        "|" + " --- |" * (head.count("|") - 1),
    ]
    for row in TABLES[table]:
        r = results.get((table, row.key))
        if r is None:
            cells = [row.name, f"{row.paper:.1f}", "not run", "", "", ""] + (
                ["", "", f"{row.paper_extra['coverage']}"] if extra else []
            )
        else:
            cells = [
                row.name,
                f"{row.paper:.1f}",
                _pct(score(r)),
                f"{_pct(score(r, '_min'))}–{_pct(score(r, '_max'))}",
                str(len(r["seeds"])),
                _pct(r["miou"]),
            ]
            if extra:
                v = r.get("views") or {}
                cells += [
                    f"{v.get('views_per_scene') or 0:.1f}",
                    _pct(v.get("coverage")),
                    f"{row.paper_extra['coverage']}",
                ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Per class (IoU %, test split; paper: ScanNet val; – : a class the test rooms lack):", ""]
    lines += ["| row | | " + " | ".join(SHORT) + " |", "|" + " --- |" * (len(SHORT) + 2)]
    for row in TABLES[table]:
        if row.paper_classes:
            lines.append(
                f"| {row.name} | paper | " + " | ".join(f"{v:.1f}" for v in row.paper_classes) + " |"
            )
        r = results.get((table, row.key))
        absent = set(r.get("absent_from_test", [])) if r else set()
        measured = (
            [_pct(None if c in absent else r["classes"].get(c)) for c in PAPER_CLASSES]
            if r
            else ["not run"] + [""] * 19
        )
        lines.append(f"| {row.name} | measured | " + " | ".join(measured) + " |")
    confused = [
        (row, results[(table, row.key)])
        for row in TABLES[table]
        if "confusion" in results.get((table, row.key), {})
    ]
    if confused:
        lines += [
            "",
            "Largest confusions (ground truth → predicted: the share of the class's test vertices, all "
            "seeds):",
            "",
            "| row | " + " | ".join(f"{k + 1}." for k in range(PAIRS)) + " |",
            "|" + " --- |" * (PAIRS + 1),
        ]
    for row, r in confused:
        pairs = [
            f"{p['truth']} → {p['predicted']} {_pct(p['share_of_truth'])} %"
            for p in confusion_pairs(np.array(r["confusion"]), PAIRS, by_share=True)
        ]
        lines.append(f"| {row.name} | " + " | ".join(pairs + [""] * (PAIRS - len(pairs))) + " |")
    return lines + [""]


def table_time(table: str, results: dict[tuple[str, str], dict]) -> str:
    """The time a table's measured rows took: each distinct command they ran or reused counted once
    (shared steps included: the corpus, the views, the image network, models other tables share)."""
    seconds: dict[str, float | None] = {}
    for row in TABLES[table]:
        for c in results.get((table, row.key), {}).get("commands", []):
            line = c["command"].replace(" --resume", "").replace(" --quiet", "")
            seconds.setdefault(line, c.get("seconds"))
    if not seconds:
        return ""
    missing = sum(v is None for v in seconds.values())
    total = sum(v for v in seconds.values() if v is not None) / 3600
    return (
        f"Time of the rows measured: {total:.1f} h of wall time over {len(seconds)} distinct commands, the "
        "shared "
        "ones included" + (f" ({missing} without a recorded time)" if missing else "") + "."
    )


def compare(lower: tuple[float, float], higher: tuple[float, float]) -> str:
    """Whether two seed ranges (min, max) keep the order lower < higher: apart, apart the other way,
    or overlapping."""
    if higher[0] > lower[1]:
        return "holds"
    if higher[1] < lower[0]:
        return "reversed"
    return "within the spread"


def verdict(lower: dict | None, higher: dict | None) -> str:
    """Whether the measured rows keep the paper's order: their seed ranges (min–max) apart."""
    if lower is None or higher is None:
        return "not run"
    got = compare(*((score(r, "_min"), score(r, "_max")) for r in (lower, higher)))
    return f"{got} (one run each: no spread)" if len(lower["seeds"]) == len(higher["seeds"]) == 1 else got


def paired(lower: Row, higher: Row, got: list[dict | None]) -> str:
    """For rows that run the same trained models (Table 4's strides: one model per seed, only the
    inference differs), each seed's difference, higher − lower, and whether all agree: the model's
    own variance, common to both rows, then drops out. "–" for rows with models of their own."""
    if not lower.trained or lower.model != higher.model or None in got:
        return "–"
    scores = [{s["seed"]: s["miou_test_classes"] for s in r["per_seed"]} for r in got]
    diffs = [scores[1][seed] - scores[0][seed] for seed in sorted(scores[0].keys() & scores[1].keys())]
    if not diffs:
        return "–"
    agree = "holds" if min(diffs) > 0 else "reversed" if max(diffs) < 0 else "mixed"
    return ", ".join(f"{100 * d:+.1f}" for d in diffs) + f" ({agree})"


def orderings_md(
    results: dict[tuple[str, str], dict], orderings: tuple[Ordering, ...] = ORDERINGS
) -> list[str]:
    """The paper's orderings, each with both rows' numbers and whether it holds."""
    rows = {(r.table, r.key): r for table in TABLES.values() for r in table}
    lines = [
        "### Orderings",
        "",
        "An ordering holds when the higher row's worst seed beats the lower row's best; "
        "reversed when the opposite holds; otherwise the seeds' ranges overlap. Rows that run the same "
        "models (Table 4) also compare seed by seed: each seed's difference, higher − lower.",
        "",
        "| table | claim | paper | measured (lower vs higher) | verdict | per seed, same models |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for o in orderings:
        lo, hi = rows[(o.table, o.lower)], rows[(o.table, o.higher)]
        got = [results.get((o.table, o.lower)), results.get((o.table, o.higher))]
        measured = " vs ".join(
            f"{_pct(score(r))} ({_pct(score(r, '_min'))}–{_pct(score(r, '_max'))})" if r else "–" for r in got
        )
        lines.append(
            f"| {o.table[-1]} | {o.claim} | {lo.paper:.1f} < {hi.paper:.1f} | {measured} | {verdict(*got)} "
            f"| {paired(lo, hi, got)} |"
        )
    return lines + [""]


def plot(results: dict[tuple[str, str], dict], path: Path) -> bool:
    """mIoU per row with the seed spread (min–max), the paper's numbers as markers."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, axes = plt.subplots(1, len(TABLES), figsize=(4.2 * len(TABLES), 4), sharey=True)
    for ax, (table, rows) in zip(axes, TABLES.items(), strict=True):
        xs = range(len(rows))
        got = [results.get((table, r.key)) for r in rows]
        mean = [100 * (score(g) or 0) if g else float("nan") for g in got]
        low = [m - 100 * score(g, "_min") if g else 0 for m, g in zip(mean, got, strict=True)]
        high = [100 * score(g, "_max") - m if g else 0 for m, g in zip(mean, got, strict=True)]
        ax.bar(xs, mean, yerr=[low, high], capsize=3, color="#4c72b0", label="measured")
        ax.plot(xs, [r.paper for r in rows], "D", color="#dd8452", label="paper")
        ax.set_xticks(list(xs), [r.name for r in rows], rotation=60, ha="right", fontsize=7)
        ax.set_title(table)
    axes[0].set_ylabel("mIoU (%)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return True


def write(results_root: Path, out: Path) -> None:
    """RESULTS.md for every budget under ``results_root`` (cpu always, with rows "not run")."""
    budgets = (
        sorted({p.name for p in results_root.iterdir() if p.is_dir()} | {"cpu"})
        if results_root.exists()
        else ["cpu"]
    )
    lines = [
        "# The paper's tables on generated rooms",
        "",
        "Regenerated by `python experiments/report.py` from "
        "`experiments/results/<budget>/<table>/<row>.json`",
        "(written by `python experiments/paper.py`). Measured numbers: mean over seeds on the held-out test",
        "split of generated rooms; the paper's: ScanNet val. mIoU is the mean IoU over the classes the test",
        'rooms hold (the same classes for every row); "benchmark rule" is `jpseg eval`\'s mIoU, '
        "where a class",
        "the test rooms lack counts 0 for a row that predicts it. An ordering counts as reproduced when the",
        "difference exceeds the seed spread (min–max). DeepLab-only rows give a vertex no view saw the label",
        "of the nearest seen vertex (`jpseg backproject --labels`); the authors' code counted it wrong.",
        "",
    ]
    for budget in budgets:
        results = load(results_root / budget)
        lines += [f"## Budget `{budget}`", ""]
        if results:
            # (rows recorded before the runner stopped calling git name their commits)
            commits = sorted(
                {c[:10] for r in results.values() for c in r.get("seed_commits") or [r.get("commit")] if c}
            )
            gens = sorted({str(r["generator_version"]) for r in results.values()})
            corpus = next(iter(results.values()))["corpus"]
            absent = sorted({c for r in results.values() for c in r.get("absent_from_test", [])})
            lines += [
                f"Generator version {', '.join(gens)}"
                + (f"; commit {', '.join(commits)}" if commits else "")
                + "; corpus "
                f"{corpus['train']}/{corpus['val']}/{corpus['test']} rooms (train/val/test, seed "
                f"{corpus['seed']})" + (f"; the test rooms hold no {', '.join(absent)}." if absent else "."),
                "",
            ]
            png = results_root / budget / "miou.png"
            if plot(results, png):
                lines += [
                    "![mIoU per "
                    f"row]({png.relative_to(out.parent) if png.is_relative_to(out.parent) else png})",
                    "",
                ]
        else:
            lines += ["No row measured yet.", ""]
        lines += orderings_md(results)
        for table in TABLES:
            lines += table_md(table, results)
            found = results_root / budget / "investigations"
            lines += {
                "table1": coverage_md(found / "coverage.json", results),
                "table3": image_md(found / "image.json", results),
                "table4": borders_md(found / "borders.json", results),
                "table5": shares_md(found / "shares.json", results),
            }.get(table, [])
    write_text(out, "\n".join(lines))


if __name__ == "__main__":
    write(HERE / "results", HERE / "RESULTS.md")
