"""Lesson and instructor text carries no script link, remote image or HTML into a tab (issue 29, item 8).

viser renders markdown with react-markdown, raw HTML unsanitised and ``data:`` URLs let
through. The oracle here is markdown-it-py (CommonMark, as viser's micromark) with raw
HTML on and every URL accepted -- as permissive as viser's page: what it renders from a
text must hold only markdown's own tags, no ``<img>``, no ``on…`` attribute, and links only
to http(s) and mailto. Every attack renders dangerous without the sanitiser (checked, so
the list tests something) and harmless with it; ordinary markdown keeps working. Then a
real lab: a lesson file with the attacks in its title, summary, intro, tasks, questions
and an outcome's label, and instructor broadcasts of them, as a raw tab receives them.
"""

from __future__ import annotations

from html.parser import HTMLParser

import pytest
from markdown_it import MarkdownIt

from uotcs_lab.classroom.overview import Progress, Row, overview_markdown
from uotcs_lab.safe_markdown import ALLOWED_SCHEMES, safe_markdown
from uotcs_lab.viser_compat import wire_markdown
from _labtools import open_session, wait_until

_MD = MarkdownIt("commonmark", {"html": True}).enable(["table", "strikethrough"])
_MD.validateLink = lambda url: True  # viser's page filters little: let the oracle see every link
MARKDOWN_TAGS = {
    "p",
    "a",
    "strong",
    "em",
    "code",
    "pre",
    "ul",
    "ol",
    "li",
    "h1",
    "h2",
    "h3",
    "h4",
    "h5",
    "h6",
    "blockquote",
    "table",
    "thead",
    "tbody",
    "tr",
    "th",
    "td",
    "br",
    "hr",
    "s",
}

ATTACKS = [
    "[click](javascript:alert(1))",
    "[c](JaVaScRiPt:alert(1))",
    "[c](  javascript:alert(1) )",
    "[c](\njavascript:alert(1))",
    "[c](<javascript:alert(1)>)",
    "[c](javascript\\:alert(1))",
    "[c](&#106;avascript:alert(1))",
    "[c](&#x6A;avascript:alert(1))",
    "[c](java&Tab;script:alert(1))",
    "[c](vbscript:msgbox(1))",
    "[c](data:text/html;base64,PHNjcmlwdD5hbGVydCgxKTwvc2NyaXB0Pg==)",
    "[c](file:///etc/passwd)",
    "[a [b] c](javascript:alert(1))",
    "[c][r]\n\n[r]: javascript:alert(1)",
    "[c][r]\n\n[r]:\n  javascript:alert(1)",
    "![pixel](https://evil.example/pixel.png?who=student)",
    "![x][i]\n\n[i]: http://evil.example/p.png",
    "![i]\n\n[i]: https://evil.example/p.png",
    "![](data:image/svg+xml,<svg onload=alert(1)>)",
    "<img src=https://evil.example/p.png>",
    "<img src=x onerror=alert(1)>",
    "<script>alert(1)</script>",
    "<a href='javascript:alert(1)'>x</a>",
    "<javascript:alert(1)>",
    "<iframe src=//evil.example>",
    "<!-- hidden --><style>*{display:none}</style>",
    "> <img src=x onerror=alert(1)>",
    "- <b onclick=alert(1)>x</b>",
    "|a|\n|-|\n|<img src=x onerror=alert(1)>|",
]


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.problems, self.links = [], []

    def handle_starttag(self, tag, attrs):
        if tag not in MARKDOWN_TAGS:
            self.problems.append(f"<{tag}>")
        for key, value in attrs:
            if key.startswith("on"):
                self.problems.append(key)
            if key in ("href", "src"):
                if (value or "").lower().startswith(ALLOWED_SCHEMES):
                    self.links.append(value)
                else:
                    self.problems.append(f"{key}={value}")

    def handle_comment(self, data):
        self.problems.append("<!--")


def rendered(text: str) -> _Tags:
    tags = _Tags()
    tags.feed(_MD.render(text))
    return tags


@pytest.mark.parametrize("attack", ATTACKS)
def test_every_attack_is_harmless_once_sanitised(attack):
    assert rendered(attack).problems, "the attack should be dangerous unsanitised (else it tests nothing)"
    assert rendered(safe_markdown(attack)).problems == []


def test_ordinary_markdown_keeps_working():
    text = (
        "**bold** *italics* `a < b && c` [the paper](https://doi.org/10.1000/x?a=1&b=2) [mail](mailto:t@uni.edu)"
        "\n\n- one\n- two\n\n1. first\n\n> a quote\n\n### A heading\n\n| a | b |\n|---|---|\n| 1 | 2 |"
    )
    html = _MD.render(safe_markdown(text))
    for tag in (
        "<strong>bold</strong>",
        "<em>italics</em>",
        "<li>one</li>",
        "<ol>",
        "<blockquote>",
        "<h3>",
        "<table>",
        '<a href="https://doi.org/10.1000/x?a=1&amp;b=2">the paper</a>',
        '<a href="mailto:t@uni.edu">mail</a>',
    ):
        assert tag in html, tag
    assert "<code>a &lt;\u2060 b &amp;&amp; c</code>" in html  # code as written: "a < b && c" (the joiner is invisible)
    assert safe_markdown("plain text, 5 % overshoot, ε > 0") == "plain text, 5 % overshoot, ε > 0"
    assert "javascript" in safe_markdown("[c](javascript:alert(1))")  # shown as text, not removed


def test_an_image_becomes_a_link_the_student_may_click():
    tags = rendered(safe_markdown("![the rig](https://lab.example.edu/rig.png)"))
    assert tags.problems == [] and tags.links == ["https://lab.example.edu/rig.png"]


def test_the_instructors_overview_shows_a_lessons_title_harmless():
    from uotcs_core.experiments.lessons import parse_lesson

    lesson = parse_lesson('title = "![p](https://evil.example/p.png) <img src=x onerror=alert(1)>"\nduration_s = 5\n')
    md = overview_markdown([Row("tab 0.1", Progress.start(lesson, 1))])
    assert rendered(md).problems == [] and "evil.example" in md


# --------------------------------------------------------------------------- a real lab
_LESSON = """title = "Hostile ![p](https://evil.example/title.png) [t](javascript:alert(1)) <img src=x onerror=alert(1)>"
summary = "![s](https://evil.example/summary.png) [s](data:text/html,x)"
duration_s = 20
intro = {intro}
tasks = {tasks}
questions = {questions}

[[outcomes]]
axis = "elevation"
metric = "final_value"
op = "between"
value = [-90, 90]
after_step = 0
label = "<img src=x onerror=alert(2)> ![o](https://evil.example/outcome.png) [o](vbscript:x)"
"""


def _toml(text: str) -> str:
    return "'''\n" + text + "\n'''"


@pytest.fixture(scope="module")
def lab_options(tmp_path_factory):
    from uotcs_core.experiments.lessons import load_lesson

    folder = tmp_path_factory.mktemp("hostile_lessons")
    tasks = "[" + ", ".join(_toml(a) for a in ATTACKS) + ', "**bold** [ok](https://ok.example)"]'
    (folder / "hostile.toml").write_text(
        _LESSON.format(intro=_toml("\n\n".join(ATTACKS)), tasks=tasks, questions="[" + _toml(ATTACKS[0]) + "]"),
        encoding="utf-8",
    )
    return {"max_sessions": 3, "lesson": load_lesson(folder / "hostile.toml"), "lesson_dir": folder}


def _shown(tab) -> list[str]:
    return [md for md in (wire_markdown(m) for m in list(tab.messages)) if md]


def test_a_hostile_lesson_file_reaches_the_tab_harmless(lab, raw_tab):
    tab, session = open_session(lab, raw_tab)
    assert wait_until(lambda: any("alert(2)" in md for md in _shown(tab)), 15)  # the outcomes are in
    texts = _shown(tab)
    assert any("evil.example/title.png" in t for t in texts) and any("evil.example/summary.png" in t for t in texts)
    assert sum(t.count("alert(1)") for t in texts) >= 2 * 20  # the attacks arrived (intro and tasks), as text
    problems = {t[:80]: p for t in texts if (p := rendered(t).problems)}
    assert problems == {}
    assert any("https://ok.example" in rendered(t).links for t in texts)  # a task's ordinary link still works


def test_hostile_broadcasts_reach_every_tab_harmless(lab, raw_tab):
    (a, sa), (b, _sb) = open_session(lab, raw_tab), open_session(lab, raw_tab)
    assert lab.desk.check_token(sa, lab.desk.token)
    sent = [x for x in ATTACKS if "\n" not in x and len(x) <= 200]
    for k, attack in enumerate(sent):
        assert lab.desk.broadcast(sa, f"m{k:02d} {attack}") >= 2
        for tab in (a, b):  # each one shown before the next: no state merged away unseen
            assert wait_until(lambda: any(f"m{k:02d} " in md for md in _shown(tab)), 10), attack
    for tab in (a, b):
        inbox = [md for md in _shown(tab) if "from your instructor" in md]
        assert len(inbox) >= len(sent)
        assert {md[:80]: p for md in inbox if (p := rendered(md).problems)} == {}
