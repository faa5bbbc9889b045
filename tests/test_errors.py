"""The one error hierarchy and its one-line message helper."""

from cfmpc.errors import CfmpcError, ConfigError, ProblemError, RobotError, SolverError, one_line


def test_every_error_is_a_cfmpc_error():
    for cls in (ConfigError, RobotError, ProblemError, SolverError):
        assert issubclass(cls, CfmpcError)


def test_one_line():
    assert one_line("first\n   second  line\n\n third") == "first second line third"
    assert one_line(ValueError("a\nb"), sep="; ") == "a; b"
    assert one_line("x" * 20, limit=8) == "xxxxx..."
    assert one_line("short", limit=8) == "short"
    assert one_line("") == ""
