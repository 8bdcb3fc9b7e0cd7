"""The progress callback every long step takes: ``progress(done, total, message)``.

Defined once here, below every other module (it imports nothing from the
package), so that the solvers, the methods and the pipeline share one type.

The contract:

* ``done`` and ``total`` count the same units of work (columns solved,
  active-set steps allowed), ``0 <= done <= total``; ``done == total`` is the
  last call of that step.
* ``message`` begins with what ``done`` and ``total`` count and then gives
  the detail, so that ``f"{done}/{total} {message}"`` (what ``bbw`` prints)
  reads on its own: ``"8/11 columns solved: column 8 in 15 active-set
  steps"``, ``"1/300 active-set steps at most: 9,462 weight entries moved
  between zero and free"``. It repeats neither ``done`` nor ``total``.
* It returns nothing; raising from it aborts the step.
"""
from __future__ import annotations

from typing import Callable

__all__ = ["Progress"]

#: ``progress(done, total, message)``, see the module docstring.
Progress = Callable[[int, int, str], None]
