import pytest

from poulbot.tooling.refusals import RefusalCounter


def test_first_of_each_kind_and_every_nth_are_logged():
    counter = RefusalCounter(log_every=3)
    logged = [counter.count("bad json") for _ in range(7)]
    assert logged == [True, False, True, False, False, True, False]
    assert counter.count("too deep") is True
    assert counter.counts == {"bad json": 7, "too deep": 1}
    assert counter.total == 8
    assert counter.summary() == "8 refused: bad json 7, too deep 1"


def test_nothing_refused_says_so_and_a_bad_period_is_refused():
    assert RefusalCounter().summary() == "none refused"
    with pytest.raises(ValueError, match="log_every"):
        RefusalCounter(log_every=0)
