"""The on-disk cache of SIFT reference descriptors: same result, computed once, never fatal.

- A verifier with a store computes each face once; a second verifier loads the same points
  and descriptors (bit for bit) and verifies the same way.
- A corrupt or mis-shaped entry is logged, counted and recomputed (then rewritten).
- A directory that cannot be written costs the cache, not the service.
- ``EIS_CACHE_DIR=`` turns the cache off.
"""

from __future__ import annotations

import logging

import numpy as np

from services.perception import ref_store
from services.perception.core.verification import Verifier, ref_key
from services.perception.ref_store import DiskRefStore

from .conftest import synthetic_face_view


def _bbox_of(depth):
    ys, xs = np.nonzero(depth < 7.0)
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


def test_references_are_computed_once_and_loaded_bit_for_bit(references, tmp_path) -> None:
    refs = {"B": references["B"]}
    plain = Verifier(refs)
    first = Verifier(refs, store=DiskRefStore(tmp_path))
    second_store = DiskRefStore(tmp_path)
    second = Verifier(refs, store=second_store)
    a, b, c = plain._class_refs("B"), first._class_refs("B"), second._class_refs("B")
    assert len(list(tmp_path.glob("*.npz"))) == 6
    assert second_store.counts == {"hit": 6}
    for ra, rb, rc in zip(a, b, c, strict=True):
        assert np.array_equal(ra.pts, rc.pts) and np.array_equal(ra.desc, rc.desc)
        assert np.array_equal(rb.desc, rc.desc) and np.array_equal(ra.corners, rc.corners)
    img, depth, _, _ = synthetic_face_view(references["B"][1], 1.5, 15.0, 0.4,
                                           np.random.default_rng(3))
    s1, s2 = plain.verify(img, "B", _bbox_of(depth)), second.verify(img, "B", _bbox_of(depth))
    assert s1.verified and np.array_equal(s1.inliers, s2.inliers)


def test_a_corrupt_entry_is_logged_counted_and_recomputed(references, tmp_path, caplog) -> None:
    refs = {"A": references["A"]}
    Verifier(refs, store=DiskRefStore(tmp_path))._class_refs("A")
    files = sorted(tmp_path.glob("*.npz"))
    files[0].write_bytes(b"not an npz file")
    np.savez(files[1], pts=np.zeros((3, 2), np.float32), desc=np.zeros((4, 128), np.float32))
    store = DiskRefStore(tmp_path)
    with caplog.at_level(logging.ERROR, logger="perception"):
        got = Verifier(refs, store=store)._class_refs("A")
    assert store.counts["bad"] == 2 and store.counts["hit"] == 4 and store.counts["stored"] == 2
    assert sum("computing it again" in r.getMessage() for r in caplog.records) == 2
    want = Verifier(refs)._class_refs("A")
    assert all(np.array_equal(g.desc, w.desc) for g, w in zip(got, want, strict=True))
    assert DiskRefStore(tmp_path).get(files[0].stem) is not None  # rewritten


def test_an_unwritable_directory_costs_the_cache_not_the_service(references, tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file where the directory should be")
    store = DiskRefStore(blocker / "sift-refs")
    refs = Verifier({"C": references["C"]}, store=store)._class_refs("C")
    assert len(refs) == 6 and store.counts["write_error"] == 6


def test_the_key_follows_the_pixels(references) -> None:
    gray = references["A"][0][:, :, 0].copy()
    k = ref_key(gray)
    assert k == ref_key(gray.copy())
    gray[0, 0] ^= 1
    assert ref_key(gray) != k


def test_an_empty_cache_variable_turns_the_cache_off(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv(ref_store.ENV, "")
    assert ref_store.default_store() is None
    monkeypatch.setenv(ref_store.ENV, str(tmp_path))
    assert ref_store.default_store().directory == tmp_path / ref_store.SUBDIR
