"""The repertoire dialog: each behavior with its size (rename it), each saved task (perform it)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, OptionList, Static
from textual.widgets.option_list import Option

from protocol.messages import RepertoireView


@dataclass(frozen=True)
class Rename:
    """Rename behavior ``behavior`` to ``name``."""

    behavior: str
    name: str


@dataclass(frozen=True)
class Perform:
    """Perform the saved task ``task``."""

    task: str


Picked = Rename | Perform


def behavior_line(behavior: str, name: str, segments: int, proposed: str) -> Text:
    """``b3  approach-red   12 seg`` (and what was proposed, if the teacher renamed it)."""
    line = Text(f"{behavior:<4}", style="dim")
    line.append(f" {name}", style="bold green")
    line.append(f"  {segments} seg{'' if segments == 1 else 's'}")
    if proposed and not name.startswith(proposed):  # the teacher's name, not a numbered twin
        line.append(f" (proposed {proposed})", style="dim")
    return line


class RepertoireScreen(ModalScreen[Picked | None]):
    """Behaviors and tasks; Enter on a behavior renames it, on a task performs it."""

    DEFAULT_CSS = """
    RepertoireScreen { align: center middle; }
    RepertoireScreen > Vertical {
        width: 70; max-width: 100%; height: auto; max-height: 100%;
        border: round $accent; background: $surface; padding: 0 1;
    }
    RepertoireScreen OptionList { height: auto; max-height: 14; border: none; }
    RepertoireScreen #repertoire-help { color: $text-muted; }
    RepertoireScreen Input { display: none; }
    RepertoireScreen Input.editing { display: block; }
    """

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "close", "Close")]

    def __init__(
        self, view: RepertoireView, chosen: Callable[[Picked], None] | None = None
    ) -> None:
        super().__init__()
        self.view = view
        # Called at once with what the teacher chose, before the dialog closes: the command
        # is on its way while the console repaints the screen beneath.
        self.chosen = chosen
        self._renaming: str | None = None

    def compose(self) -> ComposeResult:
        view = self.view
        options: list[Option | None] = []
        for b in view.behaviors:
            options.append(
                Option(behavior_line(b.behavior, b.name, b.segments, b.proposed), b.behavior)
            )
        if view.tasks:
            options.append(None)  # a separator
        for task in view.tasks:
            text = Text("▶ ", style="magenta")
            text.append(task.name, style="bold")
            text.append(f"  {task.steps} steps in {task.world}")
            options.append(Option(text, f"task:{task.name}"))
        with Vertical() as box:
            box.border_title = f"Repertoire · {view.demos} demonstrations (Esc closes)"
            help_text = (
                "Enter on a behavior: rename it. Enter on ▶ a task: perform it "
                "(s stops). Tasks are STORE/tasks/NAME.json."
            )
            if not view.behaviors:
                help_text = "No behavior learned yet: teach a demonstration first. " + help_text
            yield Static(help_text, id="repertoire-help", markup=False)
            yield OptionList(*options, id="repertoire-list")
            yield Input(placeholder="new name", restrict=r"[a-z0-9_.-]*", id="rename")

    def on_mount(self) -> None:
        """Start on the first entry, so Enter and the arrows work at once."""
        listing = self.query_one(OptionList)
        if listing.option_count:
            listing.highlighted = 0
        listing.focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        """A task is performed at once; a behavior opens the name field."""
        event.stop()
        value = event.option.id or ""
        if value.startswith("task:"):
            self._pick(Perform(value.removeprefix("task:")))
            return
        current = next((b.name for b in self.view.behaviors if b.behavior == value), "")
        self._renaming = value
        field = self.query_one(Input)
        field.add_class("editing")
        field.border_title = f"rename {value} ({current})"
        field.value = current
        field.focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """The typed name: sent as a rename (an empty one cancels)."""
        event.stop()
        name = event.value.strip()
        if self._renaming is not None and name:
            self._pick(Rename(self._renaming, name))
        else:
            self.dismiss(None)

    def _pick(self, picked: Picked) -> None:
        if self.chosen is not None:
            self.chosen(picked)
            self.dismiss(None)
        else:
            self.dismiss(picked)

    def action_close(self) -> None:
        """Back to the console, nothing sent."""
        self.dismiss(None)
