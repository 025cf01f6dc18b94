"""Post-flight analysis: ``flightstack analyze LOG --out DIR``.

Reads a flight log through a :class:`~.logsource.LogSource` and writes the inspection
results: ``weld_map.json`` (weld line, points, error against truth in simulation),
``weld_points.csv`` and ``report.md`` with the paper's figures (``fig3_path.png``,
``fig4_variables.png``, ``fig5_raw.png``). A tool, not onboard code: it may import
matplotlib, which the daemon never does (only :mod:`.figures` imports it, on use).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .logsource import LogFormatError, LogSource, NpzLogSource, columns, open_log, write_npz_log

__all__ = [
    "AnalyzeResult",
    "LogFormatError",
    "LogSource",
    "NpzLogSource",
    "analyze",
    "columns",
    "open_log",
    "write_npz_log",
]


@dataclass(frozen=True)
class AnalyzeResult:
    out_dir: Path
    weld_map: dict  # the content of weld_map.json
    files: tuple[Path, ...]


def analyze(
    log: str | Path | LogSource,
    out_dir: str | Path,
    config_path: str | Path | None = None,
    calibration_path: str | Path | None = None,
    mission_path: str | Path | None = None,
) -> AnalyzeResult:
    """Analyse one log into ``out_dir`` (created). The survey is the log's (the mission file
    the run flew) unless ``mission_path`` is given. Raises :class:`LogFormatError`,
    :class:`~flightstack.core.validate.ConfigError`."""
    from . import figures, outputs
    from .weld_report import analyze_inspection, inspection_settings, site_survey

    source = open_log(log) if isinstance(log, (str, Path)) else log
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg, cal = inspection_settings(
        source,
        None if config_path is None else Path(config_path),
        None if calibration_path is None else Path(calibration_path),
    )
    site = site_survey(source, None if mission_path is None else Path(mission_path))
    a = analyze_inspection(source, cfg, cal, site)
    files = [out / "weld_map.json", out / "weld_points.csv"]
    data = outputs.write_weld_map(a, files[0])
    outputs.write_points_csv(a, files[1])
    figs = {
        "Probe path over the pipe, weld detections and weld line (paper Fig. 3)": "fig3_path.png",
        "Main variables against their nominal values (paper Fig. 4)": "fig4_variables.png",
    }
    figures.path_figure(a, source, out / "fig3_path.png")
    notes = figures.variables_figure(a, source, out / "fig4_variables.png")
    if a.w is not None:
        figs["Raw signal w in time and in the complex plane (paper Fig. 5)"] = "fig5_raw.png"
        figures.raw_figure(a, out / "fig5_raw.png")
    else:
        notes.append(
            "no `ec/raw` matching `ec/features` in the log: the raw-signal figure is left out"
        )
    if a.calibration is None:
        notes.append("no calibration available: the complex-plane axes are not drawn")
    files += [out / f for f in figs.values()]
    report = out / "report.md"
    report.write_text(outputs.report_markdown(a, data, figs, notes))
    files.append(report)
    return AnalyzeResult(out, data, tuple(files))
