"""One bar per selected feature: its latest value against its declared range."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from protocol.messages import FeatureFrame, FeatureSpec


def reading(spec: FeatureSpec, value: float | None) -> str:
    """``1.23 m``, or ``no data`` for a null value."""
    if value is None:
        return "no data"
    if abs(value) < 0.005:
        value = 0.0  # no "-0.00"
    return f"{value:.2f} {spec.unit}".rstrip()


def meter_line(
    spec: FeatureSpec,
    value: float | None,
    width: int,
    name_width: int,
    reading_width: int = 0,
) -> Text:
    """``name ███░░░ 1.23 m`` fitted to ``width`` cells; ``no data`` for a null value.

    ``reading_width`` right-aligns the reading so the bars of several meters line up.
    """
    name = spec.name[:name_width].ljust(name_width)
    text = reading(spec, value).rjust(reading_width)
    bar_width = max(width - name_width - len(text) - 2, 3)
    line = Text(name + " ", style="bold" if value is not None else "dim")
    if value is None:
        line.append("·" * bar_width, style="grey35")
        line.append(" " + text, style="dim italic")
        return line
    fraction = min(max((value - spec.low) / (spec.high - spec.low), 0.0), 1.0)
    filled = round(fraction * bar_width)
    line.append("█" * filled, style="green3")
    line.append("░" * (bar_width - filled), style="grey35")
    line.append(" " + text)
    return line


class FeatureMeters(Widget):
    """Bars for the features in the latest frame, in the order of their specs."""

    DEFAULT_CSS = """
    FeatureMeters { height: auto; min-height: 1; }
    """

    specs: reactive[tuple[FeatureSpec, ...]] = reactive((), layout=True)
    frame: reactive[FeatureFrame | None] = reactive(None)

    def render(self) -> Text:
        """All meters, one line each."""
        if not self.specs:
            return Text("no features selected yet", style="dim")
        width = max(self.size.width, 20)
        name_width = min(max(len(s.name) for s in self.specs), 15)
        values = self.frame.values if self.frame is not None else {}
        read = max(len(reading(s, values.get(s.name))) for s in self.specs)
        lines = [meter_line(s, values.get(s.name), width, name_width, read) for s in self.specs]
        return Text("\n").join(lines)
