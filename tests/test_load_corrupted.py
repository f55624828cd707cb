"""nfblocks.load on files that are not whole responses saved by nfblocks.save.

Every corrupted or foreign file, built here from a real ``nfb.save`` of a
tiny python-control response, is one ValueError that names the file and
says what is wrong with it; a file that cannot be opened stays an OSError.
"""

import json
import random
import re
import zipfile

import numpy as np
import pytest
import control as ct

import nfblocks as nfb


@pytest.fixture(scope='module')
def response():
    """A one-state, one-input, one-output response, with an attribute
    nfblocks.simulate sets."""
    tiny = ct.nlsys(lambda t, x, u, params: -x + u,
                    lambda t, x, u, params: x, states=1, inputs=1,
                    outputs=1, name='tiny')
    t = np.linspace(0.0, 1.0, 5)
    resp = ct.input_output_response(tiny, t, np.ones_like(t), [0.0])
    resp.backend = 'python-control'
    return resp


@pytest.fixture
def saved(response, tmp_path):
    path = tmp_path / 'run.npz'
    nfb.save(response, path)
    return path


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _rewrite(saved, name, **changes):
    """A copy of the saved file with entries replaced (or removed: None)."""
    arrays = _arrays(saved)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    path = saved.parent / name
    with open(path, 'wb') as f:
        np.savez(f, **arrays)
    return path


def _meta(saved):
    return json.loads(str(_arrays(saved)['meta']))


def _refused(path, phrase):
    with pytest.raises(ValueError) as info:
        nfb.load(path)
    message = str(info.value)
    assert f"cannot load {str(path)!r}" in message
    assert re.search(phrase, message), message
    return message


def test_the_saved_file_loads(saved, response):
    back = nfb.load(saved)
    np.testing.assert_array_equal(back.y, response.y)
    assert back.output_labels == response.output_labels
    assert back.backend == 'python-control'


def test_empty_file(tmp_path):
    path = tmp_path / 'empty.npz'
    path.write_bytes(b'')
    _refused(path, r"the file is empty \(0 bytes\), not an \.npz file")


def test_text_file(tmp_path):
    path = tmp_path / 'notes.npz'
    path.write_text('time,y\n0,1\n')
    message = _refused(path, r"it is not an \.npz file \(not a zip archive; "
                             r"it starts with b'time,y")
    assert 'pickle' not in message


def test_single_npy_array(tmp_path):
    path = tmp_path / 'array.npz'
    with open(path, 'wb') as f:
        np.save(f, np.arange(3.0))
    _refused(path, r"a single numpy array \(\.npy\), not an \.npz file")


@pytest.mark.parametrize('compress', [False, True])
def test_truncated_save(response, tmp_path, compress):
    path = tmp_path / 'run.npz'
    nfb.save(response, path, compress=compress)
    whole = path.read_bytes()
    path.write_bytes(whole[:len(whole) // 2])
    _refused(path, r"not a complete \.npz file: the zip archive is "
                   r"truncated or damaged")


@pytest.mark.parametrize('compress', [False, True])
def test_every_truncation_and_damaged_byte_is_a_value_error(response,
                                                            tmp_path,
                                                            compress):
    """Cut after every byte, or one byte changed at random places: never a
    raw zipfile, zlib or numpy error (a change in a part nothing reads,
    such as a timestamp, may still load)."""
    good = tmp_path / 'good.npz'
    nfb.save(response, good, compress=compress)
    whole = good.read_bytes()
    rng = random.Random(1)
    variants = [whole[:k] for k in range(0, len(whole), 7)]
    for _ in range(300):
        b = bytearray(whole)
        b[rng.randrange(len(b))] = rng.randrange(256)
        variants.append(bytes(b))
    path = tmp_path / 'bad.npz'
    for k, data in enumerate(variants):
        path.write_bytes(data)
        try:
            nfb.load(path)
        except ValueError as exc:
            assert str(exc).startswith(f"cannot load {str(path)!r}: "), exc
        else:
            assert len(data) == len(whole), f"variant {k} loaded"


def test_zip_without_the_entries_of_a_response(tmp_path):
    path = tmp_path / 'foreign.npz'
    with zipfile.ZipFile(path, 'w') as zf:
        zf.writestr('readme.txt', 'hello')
    _refused(path, r"not a response saved by nfblocks\.save \(no 'meta' "
                   r"entry; its entries: 'readme\.txt'\)")


def test_npz_missing_an_entry(saved):
    path = _rewrite(saved, 'no_time.npz', time=None)
    _refused(path, r"it misses the entry 'time' of a saved response")


def test_npz_with_a_pickled_object_array(saved):
    path = _rewrite(saved, 'pickled.npz',
                    outputs=np.array([{'a': 1}], dtype=object))
    message = _refused(path, r"entry 'outputs' holds pickled Python "
                             r"objects \(an object array\), which "
                             r"nfblocks\.load does not unpickle")
    assert 'allow_pickle' not in message


def test_metadata_not_valid_json(saved):
    text = str(_arrays(saved)['meta'])
    path = _rewrite(saved, 'bad_json.npz', meta=np.array(text[:20]))
    _refused(path, r"its metadata \(entry 'meta'\) is not valid JSON")


def test_metadata_not_a_json_object(saved):
    path = _rewrite(saved, 'list_meta.npz', meta=np.array('[1, 2]'))
    _refused(path, r"its metadata \(entry 'meta'\) must be a JSON object, "
                   r"got list")
    path = _rewrite(saved, 'number_meta.npz', meta=np.array(3.0))
    _refused(path, r"entry 'meta' must hold one string, got float64")


def test_metadata_with_a_required_key_removed(saved):
    meta = _meta(saved)
    del meta['issiso']
    path = _rewrite(saved, 'no_issiso.npz', meta=np.array(json.dumps(meta)))
    _refused(path, r"its metadata misses the key 'issiso'")


def test_metadata_value_of_the_wrong_type(saved):
    meta = _meta(saved)
    meta['multi_trace'] = 'yes'
    path = _rewrite(saved, 'typed.npz', meta=np.array(json.dumps(meta)))
    _refused(path, r"its metadata 'multi_trace' must be true/false, got "
                   r"'yes'")


def test_written_by_something_else(saved):
    meta = _meta(saved)
    meta['format'] = 'other.tool'
    path = _rewrite(saved, 'other.npz', meta=np.array(json.dumps(meta)))
    _refused(path, r"not a response saved by nfblocks\.save \(metadata "
                   r"format 'other\.tool'.*written by something else")
    meta['format'] = 'nfblocks.response'
    meta['version'] = '1'
    path = _rewrite(saved, 'version.npz', meta=np.array(json.dumps(meta)))
    _refused(path, r"format version '1', not an integer")


def test_unknown_attribute_is_refused(saved):
    meta = _meta(saved)
    meta['attributes']['y'] = [0.0]
    path = _rewrite(saved, 'attr.npz', meta=np.array(json.dumps(meta)))
    _refused(path, r"'attributes' has unknown entries \['y'\]")


def test_labels_that_do_not_match_the_array_sizes(saved):
    path = _rewrite(saved, 'labels.npz',
                    output_labels=np.array(['a', 'b', 'c']))
    _refused(path, r"inconsistent sizes: 3 output labels \(entry "
                   r"'output_labels'\) for 1 output \(.*outputs \(1, 5\)")
    path = _rewrite(saved, 'state_labels.npz',
                    state_labels=np.array(['x', 'z']))
    _refused(path, r"2 state labels \(entry 'state_labels'\) for 1 state ")


def test_arrays_that_do_not_fit_together(saved):
    path = _rewrite(saved, 'sizes.npz', outputs=np.zeros((1, 3)))
    _refused(path, r"its arrays have inconsistent sizes \(time \(5,\), "
                   r"outputs \(1, 3\).*Output vector does not match time")


def test_text_where_numbers_belong(saved):
    path = _rewrite(saved, 'text_time.npz', time=np.array(['0', '1']))
    _refused(path, r"entry 'time' holds <U1 data, not real numbers")


def test_a_file_that_cannot_be_opened_stays_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        nfb.load(tmp_path / 'missing.npz')
    with pytest.raises(OSError):          # a folder
        nfb.load(tmp_path)
