import numpy as np, ssp, cosim
def test_dbg(tmp_path):
    path = ssp.write_ssp(None, path=tmp_path / "a.ssp")
    raw, data, sc, logs = ssp.simulate(path)
    scripted = cosim.simulate(sc, ordering="jacobi", zero_start=True)
    ref = scripted.data[1:]
    out = []
    for name in cosim.DTYPE.names:
        if name in ("time","solve_time"): continue
        d = np.abs(data[name]-ref[name])
        if d.max() > 1e-9:
            k = int(np.argmax(d > 1e-9))
            out.append((name, k, data[name][k], ref[name][k], data["status"][k], ref["status"][k], data["iterations"][max(k-1,0):k+2], ref["iterations"][max(k-1,0):k+2]))
    assert not out, out
