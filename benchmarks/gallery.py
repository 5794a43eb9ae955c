"""Render every figure the command line writes, from small runs, into one folder.

``make gallery`` (or ``python benchmarks/gallery.py [--out out/gallery]``) runs each
figure-writing subcommand of ``offshore-gym`` with a small budget into its own run folder
under ``OUT/runs`` and copies every PNG to ``OUT/<command>__<name>.png``, so that all of
them can be looked at side by side.  ``OUT/index.md`` lists each figure with the command
that made it.  The budgets are chosen to finish in a few minutes on two cores; the figures
are those a user sees after the same commands (smaller samples, same layout).

``--tiny`` runs the same commands with the budgets of :data:`TINY` (seconds each, the
commands run in this process so that imports and compiled kernels are loaded once):
``tests/docs/test_gallery.py`` renders the gallery that way and checks every figure of
:data:`FIGURES`.  A command whose figures are not all written fails the gallery.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

#: name -> arguments of ``offshore-gym`` (``--out`` is added); small runs of every
#: subcommand that writes figures (the cases named in issue 11 among them).
RUNS: dict[str, list[str]] = {
    "simulate": ["simulate", "--model", "crane", "--sigma", "small", "--paths", "2000",
                 "--periods", "20", "--seed", "1"],
    "mc": ["mc", "--model", "crane", "--paths", "500", "--periods", "20", "--seed", "1"],
    "lsl": ["lsl", "--model", "crane", "--periods", "10", "--seed", "1"],
    "scales": ["scales", "--model", "crane", "--n-omega", "12", "--seed", "1"],
    "attractors": ["attractors", "--model", "barge", "--grid", "24", "--seed", "1"],
    # the free crane in the large sea after its start-up transient: a small probability
    # that subset simulation resolves level by level
    "rare": ["rare", "--model", "crane", "--sigma", "large", "--threshold", "0.3",
             "--horizon", "40", "--skip", "20", "--n", "200", "--seed", "1"],
    "train": ["train", "--timesteps", "4096", "--seed", "0"],
    "benchmark": ["benchmark", "--quick", "--seed", "0"],
}


#: name -> the same commands with budgets of seconds (``--tiny``): every figure is still
#: drawn (the layout is the same, the samples are small).
TINY: dict[str, list[str]] = {
    "simulate": ["simulate", "--model", "crane", "--sigma", "small", "--paths", "200",
                 "--periods", "5", "--seed", "1"],
    "mc": ["mc", "--model", "crane", "--paths", "100", "--periods", "10", "--seed", "1"],
    "lsl": ["lsl", "--model", "crane", "--periods", "2", "--steps", "32", "--mc-paths", "500",
            "--seed", "1"],
    "scales": ["scales", "--model", "crane", "--n-omega", "6", "--n-initial", "4",
               "--seed", "1"],
    "attractors": ["attractors", "--model", "barge", "--grid", "8", "--n-initial", "32",
                   "--seed", "1"],
    "rare": RUNS["rare"],  # already a few seconds; a smaller --n stalls below the threshold
    "train": ["train", "--timesteps", "1024", "--eval-freq", "512", "--seed", "0",
              "--hyperparams", '{"n_envs": 4, "n_steps": 128, "batch_size": 128, '
              '"n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"}'],
    "benchmark": ["benchmark", "--quick", "--episodes", "8", "--horizon", "50", "--seed", "0"],
}

#: name -> the figures its run folder holds (gallery names, ``<command>__<path>``).
FIGURES: dict[str, tuple[str, ...]] = {
    "simulate": ("max_abs_hist", "phase_plane", "timeseries"),
    "mc": ("density_strobe", "density_time", "exceedance", "jumps", "occupation"),
    "lsl": ("fig6_deformation", "fig7_mean_density", "fig8_mean_surface", "fig9_max_path",
            "mc_comparison"),
    "scales": ("frequency_response",),
    "attractors": ("basin_map", "phase_portraits"),
    "rare": ("rare_levels",),
    "train": ("learning_curve",),
    "benchmark": ("exceedance_large", "exceedance_small", "frame", "phase_plane_large",
                  "phase_plane_small", "suite_exceedance_LimitedTagline", "sway_large",
                  "sway_small"),
}


def expected_figures(names: list[str] | None = None) -> list[str]:
    """Gallery file names of the figures of the named commands (default all)."""
    return sorted(f"{n}__{f}.png" for n in (names or list(FIGURES)) for f in FIGURES[n])


def _run_here(argv: list[str]) -> tuple[int, str]:
    """``offshore-gym ARGV`` in this process (stdout dropped, stderr kept)."""
    from offshore_gym.cli.app import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, err.getvalue()


def run_all(out: Path, names: list[str], timeout: float, *, tiny: bool = False,
            in_process: bool = False) -> list[dict]:
    """Run the named commands (each into ``out/runs/<name>``), copy their PNGs to ``out``;
    returns one record per command (command line, exit code, seconds, figures, the
    expected figures missing).

    ``tiny``: the budgets of :data:`TINY`; ``in_process``: run the commands in this
    process (no ``timeout``) instead of one subprocess each.
    """
    out.mkdir(parents=True, exist_ok=True)
    exe = [sys.executable, "-m", "offshore_gym.cli"]
    records = []
    for name in names:
        folder = out / "runs" / name
        if folder.exists():
            shutil.rmtree(folder)
        argv = [*(TINY if tiny else RUNS)[name], "--out", str(folder), "-q"]
        t0 = time.perf_counter()
        if in_process:
            rc, err = _run_here(argv)
        else:
            try:
                proc = subprocess.run([*exe, *argv], capture_output=True, text=True,
                                      timeout=timeout)
                rc, err = proc.returncode, proc.stderr
            except subprocess.TimeoutExpired:
                rc, err = None, f"timed out after {timeout:.0f} s"
        seconds = time.perf_counter() - t0
        figures = []
        for png in sorted(folder.rglob("*.png")) if folder.exists() else []:
            dest = out / f"{name}__{'_'.join(png.relative_to(folder).parts)}"
            shutil.copyfile(png, dest)
            figures.append(dest.name)
        missing = sorted(set(expected_figures([name])) - set(figures))
        records.append({"name": name, "command": shlex.join(["offshore-gym", *argv]),
                        "returncode": rc, "seconds": seconds, "figures": figures,
                        "missing": missing,
                        "stderr_tail": err.strip().splitlines()[-3:] if rc else []})
        print(f"{name:<11} rc={rc} {seconds:6.1f} s  {len(figures)} figure(s)"
              + (f"; missing {', '.join(missing)}" if missing else ""), flush=True)
    return records


def write_index(out: Path, records: list[dict]) -> Path:
    """``out/index.md``: each command, its exit code and its figures."""
    lines = ["# Figure gallery", "", "Small runs of every figure-writing command "
             "(benchmarks/gallery.py).", ""]
    for r in records:
        lines += [f"## {r['name']}", "", f"`{r['command']}` -> exit {r['returncode']}, "
                  f"{r['seconds']:.0f} s", ""]
        lines += [f"![{f}]({f})" for f in r["figures"]] or ["(no figure written)"]
        if r["missing"]:
            lines += ["", f"**missing:** {', '.join(r['missing'])}"]
        lines += [f"    {t}" for t in r["stderr_tail"]] + [""]
    path = out / "index.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/gallery"))
    parser.add_argument("--only", nargs="*", choices=sorted(RUNS), default=None,
                        help="run only these commands")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per command")
    parser.add_argument("--tiny", action="store_true",
                        help="budgets of seconds (TINY), all commands in this process")
    args = parser.parse_args(argv)
    records = run_all(args.out, args.only or list(RUNS), args.timeout, tiny=args.tiny,
                      in_process=args.tiny)
    print(f"wrote {write_index(args.out, records)}")
    return 0 if all(r["returncode"] == 0 and not r["missing"] for r in records) else 1


if __name__ == "__main__":
    raise SystemExit(main())
