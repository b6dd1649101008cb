"""``uvms``: Ctrl-C gives one line and exit 130, however deep it lands.

A SIGINT inside a numba-compiled call surfaces as a ``SystemError`` whose context
is the ``KeyboardInterrupt`` (seen in CI on ``uvms campaign``); it must read as
Ctrl-C, and any other error must still propagate.
"""

import argparse

import pytest

from uvms_bringup import cli


def _raise_inside_compiled_call(args: argparse.Namespace) -> str | None:
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt:
        # implicit chaining (``__context__``), as the compiled call's error comes
        raise SystemError('CPUDispatcher(<function integrate>) returned a result '  # noqa: B904
                          'with an exception set')


def _raise_plain_error(args: argparse.Namespace) -> str | None:
    raise SystemError('not an interrupt')


def test_interrupt_chain_is_recognised():
    assert cli.interrupted_by_ctrl_c(KeyboardInterrupt())
    try:
        _raise_inside_compiled_call(argparse.Namespace())
    except SystemError as exc:
        assert cli.interrupted_by_ctrl_c(exc)
    assert not cli.interrupted_by_ctrl_c(SystemError('x'))
    looped = ValueError('loop')
    looped.__context__ = looped  # a cycle must end the walk
    assert not cli.interrupted_by_ctrl_c(looped)


def test_interrupt_inside_a_compiled_call_exits_130_with_one_line(monkeypatch, capsys):
    monkeypatch.setitem(cli.VERBS, 'campaign', ('h', _raise_inside_compiled_call))
    assert cli.main(['campaign', 'x.yaml']) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        'uvms campaign: interrupted; the finished cells are kept: run it again to resume']


def test_other_errors_still_propagate(monkeypatch):
    monkeypatch.setitem(cli.VERBS, 'campaign', ('h', _raise_plain_error))
    with pytest.raises(SystemError, match='not an interrupt'):
        cli.main(['campaign', 'x.yaml'])
