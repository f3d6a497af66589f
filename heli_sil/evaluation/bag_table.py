"""The plain-text table of analysed bags (``heli-sil analyze``).

One row per bag; below it its segments (a swap, a change of a controller's parameters) and
its warnings.
"""

from __future__ import annotations

from heli_sil.evaluation.analysis import BagReport


def format_table(reports: list[BagReport]) -> str:
    """A plain-text table, one row per bag, warnings below."""
    lines = [f"{'bag':<50} {'samples':>8} {'dur s':>7} {'MAE theta deg':>14} "
             f"{'MAE psi deg':>12}"]
    for r in reports:
        if r.error is not None:
            lines.append(f"{r.path:<50} error: {r.error}")
            continue
        lines.append(f"{r.path:<50} {r.samples:>8d} {r.duration_s:>7.2f} "
                     f"{r.mae_theta_deg:>14.6f} {r.mae_psi_deg:>12.6f}")
        if len(r.segments) > 1:
            for seg in r.segments:
                lines.append(f"    {seg['controller']:<20} t = {seg['from_s']:7.2f} .. "
                             f"{seg['to_s']:7.2f} s {seg['samples']:>6d} samples  MAE theta "
                             f"{seg['mae_theta_deg']:.6f}  psi {seg['mae_psi_deg']:.6f}"
                             + (f"  (after {seg['parameters_changed']})"
                                if seg.get("parameters_changed") else ""))
        lines.extend(f"    warning: {w}" for w in r.warnings)
        lines.extend(f"    FAULT: {f['node']} at t = {f['time_s']:.3f} s: {f['message']}"
                     + (f" (the bag's last state: t = {f['last_state_s']:.3f} s)"
                        if f["last_state_s"] is not None else "") for f in r.faults)
    return "\n".join(lines)
