"""The bounded cache: least recently used out first, a bound that holds, safe under threads."""

from concurrent.futures import ThreadPoolExecutor

import pytest

from tactile_env.bounded_cache import BoundedCache


def test_the_least_recently_used_entry_goes_first():
    cache: BoundedCache[str, int] = BoundedCache(3)
    for key, value in (("a", 1), ("b", 2), ("c", 3)):
        cache.put(key, value)
    assert cache.get("a") == 1  # a use: "b" is now the least recently used
    cache.put("d", 4)
    assert cache.keys() == ["c", "a", "d"]
    assert cache.get("b") is None
    cache.put("c", 30)  # storing again is a use too, and replaces the value
    assert cache.keys() == ["a", "d", "c"] and cache.get("c") == 30
    cache.clear()
    assert len(cache) == 0 and cache.get("a") is None


def test_the_bound_holds_under_threads():
    cache: BoundedCache[int, int] = BoundedCache(8)

    def work(start: int) -> None:
        for key in range(start, start + 500):
            cache.put(key % 40, key)
            cache.get((key * 7) % 40)

    with ThreadPoolExecutor(4) as pool:
        list(pool.map(work, range(0, 2000, 500)))
    assert len(cache) == 8 and len(set(cache.keys())) == 8


@pytest.mark.parametrize("bad", [0, -1, 2.0, True])
def test_the_bound_is_a_positive_integer(bad):
    with pytest.raises(ValueError, match="max_entries must be a positive integer"):
        BoundedCache(bad)
