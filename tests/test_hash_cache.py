"""The pipeline's hash cache (pipeline/runner.py): a file's remembered hash is reused only
while its size, mtime, inode and ctime are unchanged; the tree hash is that of every visible
file by relative name and content; a renamed stage directory keeps its files' hashes."""

import hashlib
import os
import time

from coaster_mj.pipeline.runner import HashCache


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def test_an_edit_that_keeps_size_and_mtime_is_seen(tmp_path):
    f = tmp_path / "friction.toml"
    f.write_bytes(b"mu = 0.010\n")
    cache = HashCache(tmp_path / "cache.json")
    assert cache.file(f) == _sha(b"mu = 0.010\n")
    st = f.stat()
    time.sleep(0.01)
    f.write_bytes(b"mu = 0.020\n")                              # same size
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))            # mtime set back: ctime still moves
    assert f.stat().st_mtime_ns == st.st_mtime_ns
    assert cache.file(f) == _sha(b"mu = 0.020\n")


def test_a_replaced_file_is_seen_and_the_cache_persists(tmp_path):
    f, other = tmp_path / "a.csv", tmp_path / "b.csv"
    f.write_bytes(b"1,2\n")
    other.write_bytes(b"3,4\n")
    cache = HashCache(tmp_path / "cache.json")
    cache.file(f)
    os.utime(other, ns=(f.stat().st_atime_ns, f.stat().st_mtime_ns))
    os.replace(other, f)                                         # another inode, same size and mtime
    assert cache.file(f) == _sha(b"3,4\n")
    cache.save()
    again = HashCache(tmp_path / "cache.json")
    assert again.data == cache.data and not again.dirty
    assert again.file(f) == _sha(b"3,4\n") and not again.dirty  # served from the saved cache


def test_tree_hash_names_and_contents_of_visible_files(tmp_path):
    root = tmp_path / "stage"
    (root / "config_1").mkdir(parents=True)
    (root / "config_1" / "x.parquet").write_bytes(b"x")
    (root / "config_1.csv").write_bytes(b"c")
    (root / ".hidden").write_bytes(b"h")
    (root / "__pycache__").mkdir()
    (root / "__pycache__" / "m.pyc").write_bytes(b"p")
    (root / ".stage.json").write_bytes(b"record")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "y").write_bytes(b"y")
    os.symlink(tmp_path / "elsewhere", root / "link")              # a link to a directory: not entered
    h = hashlib.sha256()
    # Path order (by parts): config_1/x.parquet before config_1.csv
    for rel, data in (("config_1/x.parquet", b"x"), ("config_1.csv", b"c")):
        h.update(rel.encode())
        h.update(_sha(data).encode())
    cache = HashCache(tmp_path / "cache.json")
    assert cache.tree(root) == h.hexdigest()
    assert cache.tree(root, skip=("config_1.csv",)) != h.hexdigest()   # a skipped name is left out


def test_a_renamed_directory_keeps_its_hashes(tmp_path):
    tmp, final = tmp_path / ".static.partial-1", tmp_path / "static"
    tmp.mkdir()
    (tmp / "summary.json").write_text("{}\n")
    cache = HashCache(tmp_path / "cache.json")
    before = cache.tree(tmp)
    tmp.rename(final)
    cache.moved(tmp, final)
    cache.dirty = False
    assert cache.tree(final) == before and not cache.dirty          # no file read again
    (final / "summary.json").write_text('{"a": 1}\n')
    assert cache.tree(final) != before
