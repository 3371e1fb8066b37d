"""Tables for the terminal (rich) and for Markdown summaries."""

from rich.table import Table

METRIC_COLUMNS = (
    ("set", "set", "{}"),
    ("controller", "controller", "{}"),
    ("disturbance", "disturbance", "{}"),
    ("diverged", "diverged", "{}"),
    ("diverged_at_s", "diverged at (s)", "{:.4g}"),
    ("max_abs_error_um", "max |e| (µm)", "{:.3g}"),
    ("rms_error_um", "rms e (µm)", "{:.3g}"),
    ("max_abs_u_V", "max |u| (V)", "{:.4g}"),
    ("max_abs_udot_V_per_s", "max |u_dot| (V/s)", "{:.4g}"),
)


def fmt(value, spec="{}"):
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    try:
        return spec.format(value)
    except (ValueError, TypeError):
        return str(value)


def metrics_table(rows, title=None, extra=()):
    """A rich Table of metric dicts (the core contract), with ``extra`` (key, header) pairs."""
    table = Table(title=title)
    cols = list(METRIC_COLUMNS) + [(k, h, "{:.4g}") for k, h in extra]
    for _, header, _ in cols:
        table.add_column(header, justify="right")
    for row in rows:
        table.add_row(*(fmt(row.get(k), spec) for k, _, spec in cols))
    return table


def markdown_table(rows, columns):
    """Markdown table; ``columns`` is a list of (key, header, format)."""
    head = "| " + " | ".join(h for _, h, _ in columns) + " |"
    rule = "|" + "|".join("---:" for _ in columns) + "|"
    body = ["| " + " | ".join(fmt(r.get(k), spec) for k, _, spec in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])
