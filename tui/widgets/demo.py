"""Salient features to record (from the feature service's registry) and start/stop."""

from __future__ import annotations

from rich.segment import Segment
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.message import Message
from textual.reactive import reactive
from textual.strip import Strip
from textual.timer import Timer
from textual.widgets import Button, OptionList, SelectionList, Static
from textual.widgets._toggle_button import ToggleButton
from textual.widgets.selection_list import Selection

from protocol.messages import FeatureSpec, FeatureSpecs

#: Pause after the last toggle before the choice is sent, so a burst of toggles is one command.
SETTLE_SECONDS = 0.4


class FeatureList(SelectionList[str]):
    """A selection list whose box is empty when unticked, not only a different color,
    so the choice reads the same on a monochrome terminal or in a text capture.

    It also toggles the option a key was pressed on: the stock list toggles whatever is
    highlighted when the message is handled, so typing "down space down space" quickly in
    a real terminal toggled the last option twice instead of two options once.
    """

    def _on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        event.prevent_default()  # or SelectionList's own handler toggles the highlight too
        self.toggle(self.get_option_at_index(event.option_index))

    def render_line(self, y: int) -> Strip:
        """The stock line, with the ``X`` blanked for an unticked feature."""
        strip = super().render_line(y)
        segments = list(strip)
        index = self.scroll_offset.y + y
        if (
            len(segments) > 2
            and segments[0].text == ToggleButton.BUTTON_LEFT
            and segments[1].text == ToggleButton.BUTTON_INNER
            and index < self.option_count
            and self.get_option_at_index(index).value not in self.selected
        ):
            segments[1] = Segment(" ", segments[1].style)
            return Strip(segments, strip.cell_length)
        return strip


class DemoPanel(Vertical):
    """The teacher picks features, reads what each means, and starts or stops recording."""

    DEFAULT_CSS = """
    DemoPanel { height: auto; }
    DemoPanel SelectionList { height: auto; max-height: 6; border: none; padding: 0; }
    DemoPanel #feature-help { height: auto; max-height: 3; color: $text-muted; }
    DemoPanel #demo-toggle { width: 100%; }
    DemoPanel SelectionList { max-height: 3; }
    DemoPanel #feature-help { max-height: 1; }
    DemoPanel:focus-within SelectionList { max-height: 6; }
    DemoPanel:focus-within #feature-help { max-height: 3; }
    DemoPanel.waiting #feature-help { max-height: 3; }
    DemoPanel.recording #feature-help { display: none; }
    DemoPanel.recording SelectionList { max-height: 2; }
    """

    class FeaturesChosen(Message):
        """The teacher changed which features to record (after a short pause)."""

        def __init__(self, names: list[str]) -> None:
            super().__init__()
            self.names = names

    class ToggleDemo(Message):
        """The teacher pressed Start or Stop."""

    recording: reactive[str | None] = reactive(None)

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.specs: dict[str, FeatureSpec] = {}
        self._user_changed = False
        self._settle: Timer | None = None

    def on_mount(self) -> None:
        """No registry yet: say so (the help line shows while the panel waits)."""
        self.add_class("waiting")

    def compose(self) -> ComposeResult:
        yield FeatureList(id="feature-list", compact=True)
        yield Static("Waiting for the feature service...", id="feature-help", markup=False)
        yield Button("Start demonstration  t", id="demo-toggle", variant="success", compact=True)

    @property
    def chosen(self) -> list[str]:
        """The features ticked, in registry order."""
        picked = set(self.query_one(SelectionList).selected)
        return [name for name in self.specs if name in picked]

    def show_specs(self, specs: FeatureSpecs) -> None:
        """Fill the list from the registry; tick what the service has selected."""
        available = specs.available or specs.selected
        selected = {spec.name for spec in specs.selected}
        listing: SelectionList[str] = self.query_one("#feature-list", SelectionList)
        if [s.name for s in available] != list(self.specs):
            self.specs = {spec.name: spec for spec in available}
            listing.clear_options()
            listing.add_options(
                Selection(spec.name, spec.name, spec.name in selected) for spec in available
            )
            self._user_changed = False
        elif not self._user_changed:
            # The service's selection wins unless the teacher is changing it right now.
            for name in self.specs:
                if name in selected:
                    listing.select(name)
                else:
                    listing.deselect(name)
        if listing.highlighted is None and self.specs:
            listing.highlighted = 0
        self._describe(listing.highlighted)

    def watch_recording(self, demo: str | None) -> None:
        button = self.query_one("#demo-toggle", Button)
        listing = self.query_one("#feature-list", SelectionList)
        # While recording the choice is locked: fold it, the boundary log needs the room.
        self.set_class(demo is not None, "recording")
        if demo is None:
            button.label = "Start demonstration  t"
            button.variant = "success"
            listing.disabled = False
        else:
            button.label = "Stop demonstration  t"
            button.variant = "error"
            listing.disabled = True

    def on_selection_list_selection_highlighted(
        self, event: SelectionList.SelectionHighlighted[str]
    ) -> None:
        self._describe(event.selection_index)

    def on_selection_list_selection_toggled(
        self, event: SelectionList.SelectionToggled[str]
    ) -> None:
        # Only the teacher's clicks and keys send SelectionToggled, never show_specs.
        self._user_changed = True
        if self._settle is not None:
            self._settle.stop()
        self._settle = self.set_timer(SETTLE_SECONDS, self._settled, name="features-settle")

    def _settled(self) -> None:
        self._settle = None
        if self._user_changed:
            self._user_changed = False
            self.post_message(self.FeaturesChosen(self.chosen))

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "demo-toggle":
            event.stop()
            self.post_message(self.ToggleDemo())

    def _describe(self, index: int | None) -> None:
        help_line = self.query_one("#feature-help", Static)
        names = list(self.specs)
        self.set_class(not names, "waiting")
        if index is None or not 0 <= index < len(names):
            help_line.update("" if names else "Waiting for the feature service...")
            return
        spec = self.specs[names[index]]
        scale = f"{spec.low:g}..{spec.high:g} {spec.unit}".rstrip()
        help_line.update(f"{scale} · {spec.description or spec.name}")
