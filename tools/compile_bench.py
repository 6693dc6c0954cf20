"""torch.compile against eager for the two parts of a PALM update step at the paper's mini-batch (960):
the encoder GRU (ATen's, a hand-written one eager and compiled) and the policy MLP head, forward+backward."""
import json, time, torch
torch.set_num_threads(1); torch.manual_seed(0)
N, W, E, H = 960, 4, 12, 64
gru = torch.nn.GRU(E, H, batch_first=True)
x = torch.randn(N, W, E)
def manual(x):
    w_ih, w_hh, b_ih, b_hh = gru.weight_ih_l0, gru.weight_hh_l0, gru.bias_ih_l0, gru.bias_hh_l0
    gi = torch.nn.functional.linear(x, w_ih, b_ih)
    h = x.new_zeros(x.shape[0], H)
    for t in range(x.shape[1]):
        gh = torch.nn.functional.linear(h, w_hh, b_hh)
        i_r, i_z, i_n = gi[:, t].chunk(3, 1); h_r, h_z, h_n = gh.chunk(3, 1)
        r = torch.sigmoid(i_r + h_r); z = torch.sigmoid(i_z + h_z)
        n = torch.tanh(i_n + r * h_n)
        h = (h - n) * z + n
    return h
aten = lambda x: gru(x)[1][-1]
head = torch.nn.Sequential(torch.nn.Linear(8 + 4, 100), torch.nn.Tanh(), torch.nn.Linear(100, 100), torch.nn.Tanh(), torch.nn.Linear(100, 4))
feats = torch.randn(N, 12)
def timed(f, inp, reps=200):
    for _ in range(10): f(inp).pow(2).sum().backward()
    t = time.perf_counter()
    for _ in range(reps): f(inp).pow(2).sum().backward()
    return (time.perf_counter() - t) / reps * 1e3
out = {"same_forward": bool(torch.equal(manual(x), aten(x)))}
out["gru_aten_ms"] = timed(aten, x)
out["gru_manual_eager_ms"] = timed(manual, x)
t = time.perf_counter(); cm = torch.compile(manual); cm(x).sum().backward(); out["gru_compile_s"] = time.perf_counter() - t
out["gru_manual_compiled_ms"] = timed(cm, x)
out["head_eager_ms"] = timed(head, feats)
t = time.perf_counter(); ch = torch.compile(head); ch(feats).sum().backward(); out["head_compile_s"] = time.perf_counter() - t
out["head_compiled_ms"] = timed(ch, feats)
print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}))
