import numpy as np
import pytest

from mocagen.errors import InputFileError
from mocagen.sampling.identities import IdentityBank, load_identity_bank, save_identity_bank


def _bank(n=5):
    rng = np.random.default_rng(0)
    return IdentityBank(
        ids=np.array([f"b{i}" for i in range(n)]),
        betas=rng.normal(size=(n, 50)).astype(np.float32),
        meta={"sex": np.array(["male", "female"] * (n // 2) + ["male"] * (n % 2)), "stature_m": rng.uniform(1.5, 1.9, n)},
    )


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_round_trip(tmp_path, suffix):
    bank = _bank()
    p = save_identity_bank(bank, tmp_path / f"bank{suffix}")
    back = load_identity_bank(p)
    assert list(back.ids) == list(bank.ids)
    assert np.abs(back.betas - bank.betas).max() < 1e-5
    assert list(back.meta["sex"]) == list(bank.meta["sex"])
    assert np.abs(back.meta["stature_m"] - bank.meta["stature_m"]).max() < 1e-6
    assert not list(tmp_path.glob("*.incomplete"))


def _write_csv(path, rows, width=50):
    header = "id," + ",".join(f"beta_{k}" for k in range(width))
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def test_csv_errors_name_file_and_line(tmp_path):
    ok = ",".join(["0.1"] * 50)
    p = _write_csv(tmp_path / "wide.csv", ["a," + ok], width=49)
    with pytest.raises(InputFileError, match=r"wide.csv:1: expected 50 beta_k columns, found 49"):
        load_identity_bank(p)
    p = _write_csv(tmp_path / "nan.csv", ["a," + ok, "b," + ",".join(["nan"] * 50)])
    with pytest.raises(InputFileError, match=r"nan.csv:betas: expected finite coefficients, found NaN/inf in identity 'b'"):
        load_identity_bank(p)
    p = _write_csv(tmp_path / "dup.csv", ["a," + ok, "a," + ok])
    with pytest.raises(InputFileError, match=r"duplicate id 'a'"):
        load_identity_bank(p)
    p = _write_csv(tmp_path / "text.csv", ["a," + ok, "b,x" + "," + ",".join(["0"] * 49)])
    with pytest.raises(InputFileError, match=r"text.csv:3: expected numeric beta values"):
        load_identity_bank(p)
    p = _write_csv(tmp_path / "short.csv", ["a,0.1,0.2"])
    with pytest.raises(InputFileError, match=r"short.csv:2: expected 51 fields, found 3"):
        load_identity_bank(p)


def test_npz_errors(tmp_path):
    p = tmp_path / "b.npz"
    np.savez(p, ids=np.array(["a", "b"]), betas=np.zeros((2, 10)))
    with pytest.raises(InputFileError, match=r"b.npz:betas: expected 50 shape coefficients per identity, found shape \(2, 10\)"):
        load_identity_bank(p)
    np.savez(p, betas=np.zeros((2, 50)))
    with pytest.raises(InputFileError, match=r"expected an array 'ids'"):
        load_identity_bank(p)
    with pytest.raises(InputFileError, match="suffix '.txt'"):
        (tmp_path / "x.txt").write_text("id\n")
        load_identity_bank(tmp_path / "x.txt")


def test_sampled_bank_is_a_realistic_population(template, tmp_path):
    pytest.importorskip("anny")
    from mocagen.sampling.identities import sample_identity_bank

    bank = sample_identity_bank(40, seed=3, template=template)
    assert bank.betas.shape == (40, 50) and len(set(bank.ids)) == 40
    assert bank.template_hash == template.content_hash
    stature = bank.meta["stature_m"]
    assert 1.45 < stature.min() and stature.max() < 2.05
    assert 15.0 < bank.meta["bmi"].min() and bank.meta["bmi"].max() < 45.0
    assert set(bank.meta["sex"]) == {"male", "female"}
    # the projection keeps bodies apart: pairwise beta distances are not degenerate
    d = np.linalg.norm(bank.betas[:, None] - bank.betas[None], axis=-1)
    assert np.median(d[np.triu_indices(40, 1)]) > 3.0
    again = sample_identity_bank(40, seed=3, template=template)
    assert np.array_equal(again.betas, bank.betas)  # deterministic for a seed


def test_banks_that_do_not_hold_one_body_per_id_are_refused(tmp_path):
    p = tmp_path / "b.npz"
    np.savez(p, ids=np.array(["a", "b"]), betas=np.zeros((5, 50)))
    with pytest.raises(InputFileError, match=r"b.npz:betas: expected one row of coefficients per id \(2\), found 5 rows"):
        load_identity_bank(p)
    np.savez(p, ids=np.array(["a", "b"]), betas=np.full((2, 50), 1e30))
    with pytest.raises(InputFileError, match=r"b.npz:betas: expected coefficients within \+-100 .*, found 1e\+30 in identity 'a' \(2 rows\)"):
        load_identity_bank(p)
    np.savez(p, ids=np.array(["a"]), betas=np.array([["x"] * 50]))
    with pytest.raises(InputFileError, match=r"b.npz:betas: expected numeric coefficients, found an array of <U1"):
        load_identity_bank(p)
    wide = _write_csv(tmp_path / "wide.csv", ["a," + ",".join(["0"] * 49) + "," + "1" * 200_000])
    with pytest.raises(InputFileError, match=r"wide.csv: expected a CSV identity bank, found a field the CSV reader refuses"):
        load_identity_bank(wide)
    (tmp_path / "latin.csv").write_bytes(b"\xffid,beta_0\n")
    with pytest.raises(InputFileError, match=r"latin.csv: expected UTF-8 text, found byte 0xff at offset 0"):
        load_identity_bank(tmp_path / "latin.csv")
