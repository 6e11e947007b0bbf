"""A run's log on a Processing feedback, that reads clean in the dialog and under ``qgis_process``.

QGIS 3.22's ``qgis_process`` (its ``ConsoleFeedback``) draws the progress bar as dots and tens
on one line of stdout ("0...10...20"), flushed after each tick, ended only at 100 % by
" - done." and a newline. Every ``setProgressText``, ``pushInfo``, ``pushCommandInfo``,
``pushDebugInfo`` and ``pushConsoleInfo`` is printed as its text and a newline, and
``pushWarning`` as "WARNING:" and its text, to the same stdout, so a line given while the bar
runs is glued to its dots. With ``--json`` it draws no bar, prints none of these and keeps the
log for the JSON document. The desktop dialog shows the progress text above its bar and writes
it to its log, as it writes every info line, in a log of its own.

:class:`RunLog` therefore starts a line given while the dots run on a line of its own, and
under ``qgis_process`` shows the levels done and the time left (SPEC §13,
:class:`~..core.progress.TimeLeft`) once per tenth of the bar and at the last level, so that the
bar's stretches stay readable between them; the dialog gets the line after every level.
"""
from __future__ import annotations

#: ticks of qgis_process's bar (a tick for each 2.5 %: a dot, or the tens at every fourth)
TICKS = 40
#: ticks between two level lines under qgis_process (a tenth of the bar)
TICKS_PER_LINE = 4


def draws_dots(feedback) -> bool:
    """Is ``feedback`` qgis_process's own, drawing its bar of dots (not in ``--json`` mode)?"""
    try:
        return (feedback.metaObject().className() == "ConsoleFeedback"
                and feedback.receivers(feedback.progressChanged) > 0)
    except (AttributeError, RuntimeError, TypeError):
        return False


def capitalized(line: str) -> str:
    """The first letter upper case (not ``str.capitalize``: "CRS" stays)."""
    return line[:1].upper() + line[1:]


class RunLog:
    """Info, warnings and the progress text of one run, given to ``feedback``.

    Under qgis_process it follows the bar's ticks as qgis_process draws them (the largest
    progress so far, 0 to :data:`TICKS`) and remembers the tick at which it last ended the
    dots' line with a line of its own: the dots' line is open when a tick was drawn since.
    """

    def __init__(self, feedback):
        self.feedback = feedback
        self.dots = draws_dots(feedback)
        self._tick = -1                  # the last tick drawn (-1: none yet)
        self._broken_at = -1             # the tick at which the dots' line was last ended
        self._level_tick = None          # the tick at the last level line shown
        if self.dots:
            feedback.progressChanged.connect(self._progress)

    def _progress(self, value: float) -> None:
        # as qgis_process: a tick for each 2.5 %, never back
        self._tick = max(self._tick, min(TICKS, max(0, int(value * TICKS / 100.0))))

    def _fresh(self, text: str) -> str:
        """``text``, after a newline when it would follow the dots on their line."""
        if self.dots and self._broken_at < self._tick < TICKS:
            self._broken_at = self._tick
            return "\n" + text
        return text

    def info(self, line: str) -> None:
        self.feedback.pushInfo(self._fresh(line))

    def warning(self, line: str) -> None:
        if self.dots and self._broken_at < self._tick < TICKS:
            self.feedback.pushInfo("")           # "WARNING:" opens its line: end the dots' first
            self._broken_at = self._tick
        self.feedback.pushWarning(line)

    def lines(self, lines) -> None:
        """The core's report lines, capitalized: warnings as warnings, the rest as information."""
        from ..core.report import WARNING
        for line in lines:
            if line.startswith(WARNING):
                self.warning(capitalized(line[len(WARNING):]))
            else:
                self.info(capitalized(line))

    def level(self, line: str, last: bool = False) -> None:
        """The levels done and the time left as the progress text: after every level in the
        dialog; under qgis_process once the bar has moved a tenth since the last one shown,
        and at the ``last`` level."""
        if self.dots:
            if not last and self._level_tick is not None and self._tick - self._level_tick < TICKS_PER_LINE:
                return
            self._level_tick = self._tick
        self.feedback.setProgressText(self._fresh(capitalized(line)))


class LevelFeedback:
    """A run's ``progress(done, total, vertices)`` for QGIS: the bar from ``start`` to
    ``start + span`` percent (through ``set_progress``, default the feedback's own), and the
    levels done and the time left as the progress text after each level (:meth:`RunLog.level`;
    :class:`~..core.progress.TimeLeft`, the command line's line).

    The dialog and ``qgis_process`` both write every progress text to the log, so the line is
    not pushed to the log as well (it would appear twice).
    """

    def __init__(self, log: RunLog, set_progress=None, start: float = 5.0, span: float = 95.0):
        self.log, self.start, self.span = log, start, span
        self.set_progress = set_progress or log.feedback.setProgress
        self.left = None

    def __call__(self, done: int, total: int, vertices: float) -> None:
        from ..core.progress import TimeLeft
        if self.left is None or done == 0:
            self.left = TimeLeft(total, vertices if done == 0 else 0.0)
            if done == 0:
                return
        self.left.update(done, vertices)
        self.set_progress(self.start + self.span * done / max(total, 1))
        self.log.level(self.left.line(), last=done >= total)
