"""``calibration_report.json`` (FORMATS.md; layout in docs/calibration.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hiatrack.io.atomic import write_text_atomic
from hiatrack.io.common import provenance

REPORT_FORMAT = "hiatrack-calibration-report"
REPORT_VERSION = 1


def build_report(result, board, config, *, command=None, skipped=(), epipolar=None,
                 timing=None) -> dict:
    """The report as a JSON-ready dict.

    Parameters
    ----------
    result : hiatrack.calibration.rig_calibration.CalibrationResult
    board : Board
    config : CalibrationConfig
    command : str, optional
    skipped : sequence of (str, str)
        Unreadable images skipped with ``--skip-bad-images``: (file, reason).
    epipolar : dict, optional
        The epipolar check's summary.
    timing : dict, optional
        Seconds spent per stage.
    """
    rep = provenance(REPORT_FORMAT, REPORT_VERSION, command)
    rep.update({
        "board": {k: v for k, v in {
            "type": board.type, "columns": board.columns, "rows": board.rows,
            "square_length": board.square_length, "marker_length": board.marker_length,
            "dictionary": board.dictionary}.items() if v is not None},
        "reference": result.reference,
        "world": result.rig.world,
        "intrinsics_model": config.intrinsics_model,
        "loss": config.loss,
        "loss_scale_px": config.loss_scale_px,
        "converged": bool(result.converged),
        "rms_px": _f(result.rms_px),
        "initial_rms_px": _f(result.initial_rms_px),
        "cameras": {
            name: {
                "rms_px": _f(s.rms_px),
                "views": s.views,
                "intrinsics_views": s.intrinsics_views,
                "extrinsics_views": s.extrinsics_views,
                "corners": s.corners,
                "intrinsics_from": s.intrinsics_source,
                "initial_rms_px": _f(s.initial_rms_px),
                "chain": list(result.chains[name]),
            }
            for name, s in result.cameras.items()
        },
        "pairs": [
            {"cameras": list(p.cameras), "rms_px": _f(p.rms_px),
             "pairwise_rms_px": _f(p.pairwise_rms_px), "shared_frames": p.shared_frames,
             "shared_corners": p.shared_corners}
            for p in result.pairs
        ],
        "chain_deviations": [
            {"camera": d.camera, "chain_a": list(d.chain_a), "chain_b": list(d.chain_b),
             "delta_t_normalized": _f(d.delta_t_normalized), "delta_rx_deg": _f(d.delta_rx_deg),
             "delta_ry_deg": _f(d.delta_ry_deg), "delta_rz_deg": _f(d.delta_rz_deg)}
            for d in result.deviations
        ],
        "frames": result.frames,
        "skipped_images": {"count": len(skipped),
                           "files": [{"file": f, "reason": r} for f, r in skipped]},
    })
    if epipolar is not None:
        rep["epipolar"] = epipolar
    if timing is not None:
        rep["timing_s"] = {k: _f(v) for k, v in timing.items()}
    return rep


def dumps_report(report: dict) -> str:
    return json.dumps(report, indent=2, allow_nan=False) + "\n"


def write_report(path: str | Path, report: dict) -> None:
    write_text_atomic(path, dumps_report(report))


def _f(x) -> float | None:
    """JSON-safe float: None for NaN."""
    x = float(x)
    return None if not np.isfinite(x) else x
