"""The noise-scale bisection shared by the synthesis diagnoses of the tube search and of the
scheduled search (tubempc.tubes.noise_scale.largest_noise_scale)."""

from __future__ import annotations

import math

import pytest

from tubempc.tubes.noise_scale import NOISE_MIN, NOISE_STEPS, largest_noise_scale


@pytest.mark.parametrize("threshold", [0.3, 0.01, 0.999, 2.0 ** -9.5])
def test_bisection_brackets_the_threshold(threshold):
    tried = []

    def ok(c):
        tried.append(c)
        return c <= threshold

    c = largest_noise_scale(ok)
    width = -math.log2(NOISE_MIN) / 2 ** NOISE_STEPS      # log2 width of the final bracket
    assert c <= threshold < c * 2.0 ** width * (1 + 1e-12)
    assert len(tried) == 1 + NOISE_STEPS


def test_none_when_even_the_smallest_scale_fails():
    tried = []
    assert largest_noise_scale(lambda c: tried.append(c) or False) is None
    assert tried == [NOISE_MIN]


def test_the_scheduled_diagnosis_uses_the_same_bisection():
    from tubempc.scheduled import search as scheduled_search

    assert scheduled_search.largest_noise_scale is largest_noise_scale
    assert scheduled_search.NOISE_MIN == NOISE_MIN
