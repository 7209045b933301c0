"""What a student types into a slider's box: taken as typed, or refused naming the range.

viser 1.1.1 pairs every slider with a number box (Mantine's NumberInput), which drops
whatever is not a digit, a point or a minus as it is typed and sends every prefix:
"abc" emptied the elevation setpoint's box with no message, "-1e9" became −19°, and a
number out of range was clamped when the box lost focus, silently too (issue 24). In
the lab's pages a script (``_BOXES_JS``) takes the typing out of Mantine's hands: the
box keeps the text as typed and nothing is sent while the student types. Once the
typing has paused (``typed_numbers.SETTLE_S``), on Enter, or when the box loses focus:

* a number (plain or scientific notation, read as ``typed_numbers.parse_number`` reads
  it) within the slider's range goes to Mantine as typed digits, and the page sends it
  as a drag of the slider would: the session's setter takes or refuses it as ever;
* anything else -- not a number, or a number out of the range -- goes as text to the
  tab's hidden *channel* field, and :class:`SliderBoxes` refuses it with
  ``parse_number``'s message naming the text and the range ("elevation setpoint =
  '-1e9' is out of range; allowed -45 to 45 deg"), worded as the message guard refuses
  an out-of-range number a doctored page sends to the slider itself; the box shows the
  value in force again.

Arrow keys in a box step the value as before; Escape puts the value in force back. The
channel only ever produces a refusal in its own tab: it changes nothing, so the label
and range the page sends with the text serve only to word that refusal. Where viser's
internals may not be used (``viser_compat.internals_usable``) nothing is installed and
the boxes are Mantine's.
"""

from __future__ import annotations

import json
import math
from numbers import Real

from .. import viser_compat
from ..server.isolation import short
from ..live.limits import RefusedChange
from ..logs import session_log
from ..notify import NOT_APPLIED, notify
from ..live.typed_numbers import SETTLE_S, parse_number

__all__ = ["SliderBoxes", "CHANNEL_LABEL", "install"]

CHANNEL_LABEL = "typed into a slider's box"  # the hidden field's label (tests find it by it)
_MAX_TEXT = 200  # characters of typed text the page sends on (parse_number shows 40)

# A slider's box: the <input> of the NumberInput that sits beside a Mantine slider in one
# row (viser's SliderComponent: <Flex><Slider id=uuid/><NumberInput/></Flex>). Listeners
# on `document` in the capture phase see its events before React (listening on its root
# <div>): stopping `input` and `change` there keeps each keystroke from Mantine, so the
# box shows what was typed and sends nothing; stopping `focusout` after a commit keeps
# Mantine's blur from writing its old value back. A commit hands React a text it takes
# as typed digits (the value setter, then an `input` event marked as ours), or hands the
# channel field a JSON [count, label, lo, hi, text] the same way. The range is the
# slider thumb's aria-valuemin/-max, the value in force its aria-valuenow.
_BOXES_JS = """(() => {
  if (window.__uotcsSliderBoxes) return;
  window.__uotcsSliderBoxes = true;
  const CHANNEL = %(channel)s, SETTLE_MS = %(settle_ms)d, MAX = %(max_text)d;
  const NUMBER = /^[+-]?(?:\\d+(?:\\.\\d*)?|\\.\\d+)(?:[eE][+-]?\\d+)?$/;
  const setValue = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
  const timers = new Map();
  let count = 0;
  const sliderOf = (el) => {
    if (!(el instanceof HTMLInputElement)) return null;
    const box = el.closest(".mantine-NumberInput-root");
    return box && box.parentElement ? box.parentElement.querySelector(":scope > .mantine-Slider-root") : null;
  };
  const thumbOf = (slider) => slider.querySelector("[role=slider]");
  const give = (input, text) => {
    setValue.call(input, text);
    const event = new Event("input", {bubbles: true});
    event.__uotcs = true;
    input.dispatchEvent(event);
  };
  const settle = (input) => { clearTimeout(timers.get(input)); timers.delete(input); };
  const restore = (input, slider) => {
    const thumb = thumbOf(slider);
    if (thumb) setValue.call(input, thumb.getAttribute("aria-valuenow") || "");
  };
  const commit = (input) => {
    settle(input);
    const slider = sliderOf(input), thumb = slider && thumbOf(slider);
    if (!thumb) return;
    const text = input.value, clean = text.trim().replace(/\\u2212/g, "-");
    const lo = Number(thumb.getAttribute("aria-valuemin")), hi = Number(thumb.getAttribute("aria-valuemax"));
    const value = Number(clean);
    if (NUMBER.test(clean) && Number.isFinite(value) && value >= lo && value <= hi) {
      // From an empty box: react-number-format reads a change as the edit at the caret
      // between its old text and the new one ("-15" -> "12.5" came out as 15).
      give(input, "");
      give(input, value.toLocaleString("en-US", {useGrouping: false, maximumFractionDigits: 20}));
      return;
    }
    restore(input, slider);
    const channel = document.querySelector('div:has(> div > p > label[for="' + CHANNEL + '"]) input');
    if (clean === "" || !channel) return;
    const label = document.querySelector('label[for="' + CSS.escape(slider.id) + '"]');
    count += 1;
    give(channel, JSON.stringify([count, label ? label.textContent : "", lo, hi, text.slice(0, MAX)]));
  };
  document.addEventListener("input", (event) => {
    const input = event.target;
    if (event.__uotcs || !sliderOf(input)) return;
    event.stopPropagation();
    settle(input);
    timers.set(input, setTimeout(() => commit(input), SETTLE_MS));
  }, true);
  document.addEventListener("change", (event) => {
    if (!event.__uotcs && sliderOf(event.target)) event.stopPropagation();
  }, true);
  document.addEventListener("keydown", (event) => {
    const input = event.target, slider = sliderOf(input);
    if (!slider || !timers.has(input)) return;
    if (event.key === "Enter") commit(input);
    else if (event.key === "Escape") { settle(input); restore(input, slider); }
    else if (["ArrowUp", "ArrowDown", "PageUp", "PageDown"].includes(event.key)) {
      settle(input); restore(input, slider);  // Mantine steps the value in force
    }
  }, true);
  document.addEventListener("focusout", (event) => {
    if (!timers.has(event.target)) return;
    commit(event.target);
    event.stopPropagation();  // Mantine's blur would write the value it had before back
  }, true);
})();"""


def _label_parts(label: str) -> tuple[str, str]:
    """("elevation setpoint", "deg") of "elevation setpoint (deg)"."""
    name, _, rest = label.partition(" (")
    return name.strip() or "the value", rest[:-1] if rest.endswith(")") else ""


class SliderBoxes:
    """One tab's hidden channel for what its slider boxes refuse (see the module docstring)."""

    def __init__(self, gui, client):
        self.client = client
        self.channel = gui.add_text(CHANNEL_LABEL, "", hint="Filled by the page's script; never shown")
        self.channel.on_update(self._typed)

    def _typed(self, event) -> None:
        if event.client is None:  # set from Python: nothing typed
            return
        notify(self.client, NOT_APPLIED, self.refusal(self.channel.value))

    def refusal(self, payload) -> str:
        """The refusal of what a box's script sent (``[count, label, lo, hi, text]`` as
        JSON): the typed text and the slider's range, in ``parse_number``'s words."""
        try:
            _, label, lo, hi, text = json.loads(payload)
            ok = (
                isinstance(label, str)
                and isinstance(text, str)
                and len(label) <= _MAX_TEXT
                and all(isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v) for v in (lo, hi))
                and lo <= hi
            )
        except (TypeError, ValueError):
            ok = False
        if not ok:
            session_log(self.client).warning("a slider box's channel got %s", short(payload))
            return f"{short(payload)} is no text typed into a slider's box; allowed: what the page's slider boxes send"
        name, unit = _label_parts(label)
        try:
            parse_number(text[:_MAX_TEXT], name, lo, hi, unit)
        except RefusedChange as exc:
            return str(exc)
        # A number in range the page took for out of range (its slider changed meanwhile).
        return f"{name} = {text!r} was not taken; allowed: a number from {lo:g} to {hi:g} {unit}, typed again"


def install(gui, client) -> SliderBoxes | None:
    """Make every slider box of ``client``'s page take text as typed (the module
    docstring): the hidden channel field in ``gui``, its style, the page script.
    Returns None, and installs nothing, where viser's internals may not be used."""
    if not viser_compat.internals_usable():
        return None
    boxes = SliderBoxes(gui, client)
    uuid = viser_compat.widget_uuid(boxes.channel)
    if uuid is None:
        boxes.channel.remove()
        return None
    # The channel's whole row (viser: <Box><Flex><Box><p><label for=uuid>…): never seen.
    gui.add_html(f'<style>div:has(> div > div > p > label[for="{uuid}"]) {{ display: none; }}</style>')
    source = _BOXES_JS % {"channel": json.dumps(uuid), "settle_ms": round(SETTLE_S * 1000), "max_text": _MAX_TEXT}
    # viser_compat has no public call for a page script of the lab's own (its own scripts
    # go through this one helper, behind the same internals check).
    viser_compat._run_in_page(client, source, "make slider boxes take text as typed")
    return boxes
