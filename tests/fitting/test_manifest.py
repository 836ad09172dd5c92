"""Batch manifests: the CSV and case-folder readers and their bad inputs (no fit, no compile)."""

import pytest

from fitting import InputError, manifest_items, read_manifest


@pytest.fixture()
def folder(tmp_path):
    (tmp_path / "a.exr").write_bytes(b"x")
    (tmp_path / "b.exr").write_bytes(b"x")
    (tmp_path / "scene.json").write_text("{}")
    (tmp_path / "x.alm").write_text("")
    return tmp_path


def _manifest(folder, text):
    path = folder / "m.csv"
    path.write_text(text)
    return path


def test_rows_paths_and_options(folder):
    items = read_manifest(_manifest(folder, "id,kind,data,scene,time,free,max_pixels,ssa,gains\n"
                                            "a,image,a.exr,scene.json,2024-05-01T10:00:00Z,\"c,v\",512,0.9,yes\n"
                                            "b,image,b.exr,scene.json,,,,,\n"
                                            "site,aeronet,x.alm,,,,,aeronet,\n"))
    assert [i.id for i in items] == ["a", "b", "site"] and all(i.error is None for i in items)
    a, b, site = items
    assert a.data == folder / "a.exr" and a.scene == folder / "scene.json" and a.time == "2024-05-01T10:00:00Z"
    assert a.options == {"free": "c,v", "max_pixels": 512, "ssa": 0.9, "gains": True}
    assert b.options == {} and b.time is None
    assert site.scene is None and site.options == {"ssa": "aeronet"}


@pytest.mark.parametrize("header, words", [
    ("id,kind,data\n", "no column scene"),
    ("id,data\n", "no column kind, scene"),
    ("id,kind,data,scene,fre\n", "unknown column 'fre' (did you mean 'free'?)"),
    ("id,kind,data,scene,id\n", "repeats the column id"),
])
def test_bad_header_is_one_line(folder, header, words):
    with pytest.raises(InputError) as e:
        read_manifest(_manifest(folder, header + "a,image,a.exr,scene.json\n"))
    assert words in str(e.value) and "\n" not in str(e.value) and "fix:" in str(e.value)


def test_bad_rows_keep_their_error_and_the_others_stay(folder):
    items = read_manifest(_manifest(folder, "id,kind,data,scene,max_pixels\n"
                                            "a,image,a.exr,scene.json,\n"
                                            "a,image,b.exr,scene.json,\n"
                                            "c,image,missing.exr,scene.json,\n"
                                            "d,photo,a.exr,scene.json,\n"
                                            "e,image,a.exr,nope.json,\n"
                                            "f,image,a.exr,scene.json,-3\n"
                                            "g,spectrum,a.exr,,\n"
                                            "b,image,b.exr,scene.json,\n"))
    errors = {i.id: i.error for i in items}
    assert errors["a"] is None and errors["b"] is None
    assert "given twice" in errors["a#line3"]
    assert "does not exist" in errors["c"] and "missing.exr" in errors["c"]
    assert "unknown kind 'photo'" in errors["d"]
    assert "scene file 'nope.json' does not exist" in errors["e"]
    assert "max_pixels '-3' is not valid" in errors["f"]
    assert "needs a scene file" in errors["g"]
    assert all("\n" not in (e or "") and "fix:" in e for e in errors.values() if e)


def test_empty_or_missing_manifest(tmp_path):
    with pytest.raises(InputError, match="is empty"):
        read_manifest(_manifest(tmp_path, "\n"))
    with pytest.raises(InputError, match="does not exist"):
        manifest_items(tmp_path / "none.csv")


def test_case_folders_and_globs(tmp_path):
    for name in ("day1", "day2"):
        d = tmp_path / "cases" / name
        d.mkdir(parents=True)
        (d / "sky.exr").write_bytes(b"x")
        (d / "scene.json").write_text("{}")
    bad = tmp_path / "cases" / "day3"
    bad.mkdir()
    (bad / "one.exr").write_bytes(b"x")
    (bad / "two.png").write_bytes(b"x")
    (bad / "scene.json").write_text("{}")
    items = manifest_items(tmp_path / "cases")
    assert [i.id for i in items] == ["day1", "day2", "day3"]
    assert items[0].kind == "image" and items[0].data.name == "sky.exr" and items[0].error is None
    assert "exactly one data file" in items[2].error
    assert [i.id for i in manifest_items(str(tmp_path / "cases" / "day[12]"))] == ["day1", "day2"]
    assert [i.id for i in manifest_items(tmp_path / "cases" / "day1")] == ["day1"]
    with pytest.raises(InputError, match="holds no case folder"):
        manifest_items(str(tmp_path / "nothing*"))


def test_case_folders_ignore_the_files_their_scene_names_and_take_a_brackets_first_frame(tmp_path):
    import json

    one = tmp_path / "cam" / "a"
    one.mkdir(parents=True)
    for name in ("sky.dng", "qe.csv", "mask.png", "flat.npy"):
        (one / name).write_bytes(b"x")
    (one / "scene.json").write_text(json.dumps({"color": {"space": "camera", "response": "qe.csv"},
                                                "mask": "mask.png", "flat_field": "flat.npy"}))
    br = tmp_path / "cam" / "b"
    br.mkdir()
    for name in ("f1.npy", "f2.npy", "f3.npy"):
        (br / name).write_bytes(b"x")
    (br / "scene.json").write_text(json.dumps({"frames": [{"file": "f2.npy", "exposure_s": 0.01},
                                                          {"file": "f1.npy", "exposure_s": 0.1}]}))
    items = {it.id: it for it in manifest_items(tmp_path / "cam")}
    assert items["a"].error is None and items["a"].kind == "image" and items["a"].data.name == "sky.dng"
    assert items["b"].error is None and items["b"].data.name == "f2.npy"


def test_direct_sun_column(folder):
    from fitting._batch_single import fit_kwargs

    items = read_manifest(_manifest(folder, "id,kind,data,scene,direct\n"
                                            "s1,aeronet,x.alm,,d1.lev15;sub/d2.lev15\n"
                                            "s2,aeronet,x.alm,,none\n"
                                            "s3,aeronet,x.alm,,\n"))
    s1, s2, s3 = items
    assert s1.options["direct"] == f"{folder / 'd1.lev15'};{folder / 'sub' / 'd2.lev15'}"
    assert fit_kwargs(s1.options)["direct"] == [str(folder / "d1.lev15"), str(folder / "sub" / "d2.lev15")]
    assert fit_kwargs(s2.options)["direct"] is None and "direct" not in fit_kwargs(s3.options)
