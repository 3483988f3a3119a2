"""vln_import on state dicts written by python3-torch from modules with the reference code
bases' parameter names and shapes (seeded random weights, tiny sizes):
  - seq2seq: the imported run's first decoder step (vln_import --probe-step) gives the logits of
    a Python re-implementation of MatterSim's EncoderLSTM + AttnDecoderLSTM forward pass (eval
    mode) on the same tokens and feature; vln_eval --run decodes the imported run;
  - speaker_follower and envdrop: the follower's ENC/DEC snapshots and EnvDrop's state_dict
    checkpoint ({'encoder'|'decoder'|'critic': {'state_dict', 'epoch', 'optimizer'}}): the
    imported run's first decoder step (vln_import --probe-step) gives the logits of Python
    re-implementations of the reference follower / listener (eval mode), and the runs decode;
  - the speakers (Speaker-Follower's ENC/DEC snapshots, EnvDrop's {'encoder'|'decoder'}
    checkpoint): the imported run's teacher-forced logits (vln_import --probe-step) equal
    Python re-implementations of the reference speakers' forward passes (eval mode) on the same
    route and words, and vln_eval --run decodes the run's instructions;
  - a missing, extra or mis-shaped tensor is refused (exit 2) naming it.
Usage: test_reference_import.py BUILD_DIR REPO_DIR. Exit 77 (skipped) without torch."""
import json
import os
import subprocess
import sys
import tempfile

try:
    import torch
    import torch.nn as nn
except ImportError:
    print("SKIP: python3-torch is not installed for " + sys.executable)
    sys.exit(77)

build, repo = sys.argv[1], sys.argv[2]
vln_import = os.path.join(build, "bin", "vln_import")
vln_world = os.path.join(build, "bin", "vln_world")
vln_eval = os.path.join(build, "bin", "vln_eval")
SMALL = ["tokenizer.min_count=1", "model.hidden=16", "model.word_embedding=8",
         "model.dropout=0.5", "train.batch_size=4"]


def fail(message):
    print("FAIL: " + message)
    sys.exit(1)


def run(args, expect=0):
    done = subprocess.run(args, capture_output=True, text=True)
    if done.returncode != expect:
        fail("%s: exit %d (expected %d)\n%s%s" % (" ".join(args), done.returncode, expect,
                                                   done.stdout, done.stderr))
    return done


def recipe_args(recipe, data):
    args = ["--recipe", os.path.join(repo, "recipes", recipe), "--set",
            "data.dir=" + json.dumps(data)]
    for s in SMALL:
        args += ["--set", s]
    return args


class EncoderLSTM(nn.Module):
    """MatterSim's Seq2Seq encoder (reference digest 4): embedding, LSTM, encoder2decoder."""

    def __init__(self, vocab, embedding, hidden, bidirectional=False):
        super().__init__()
        self.embedding = nn.Embedding(vocab, embedding, padding_idx=0)
        self.lstm = nn.LSTM(embedding, hidden // 2 if bidirectional else hidden, 1,
                            batch_first=True, bidirectional=bidirectional)
        self.encoder2decoder = nn.Linear(hidden, hidden)

    def run(self, tokens, lengths):
        packed = nn.utils.rnn.pack_padded_sequence(self.embedding(tokens), lengths,
                                                   batch_first=True, enforce_sorted=False)
        out, (h, c) = self.lstm(packed)
        return nn.utils.rnn.pad_packed_sequence(out, batch_first=True)[0], h, c

    def forward(self, tokens, lengths):
        ctx, h, c = self.run(tokens, lengths)
        return ctx, torch.tanh(self.encoder2decoder(h[-1])), c[-1]


class SoftDotAttention(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.linear_in = nn.Linear(dim, dim, bias=False)
        self.linear_out = nn.Linear(2 * dim, dim, bias=False)

    def forward(self, h, context, mask):
        attn = torch.bmm(context, self.linear_in(h).unsqueeze(2)).squeeze(2)
        attn = torch.softmax(attn.masked_fill(mask, -float("inf")), 1)
        weighted = torch.bmm(attn.unsqueeze(1), context).squeeze(1)
        return torch.tanh(self.linear_out(torch.cat((weighted, h), 1)))


class AttnDecoderLSTM(nn.Module):
    """MatterSim's Seq2Seq decoder: [E_a(a) ; f] -> LSTMCell -> attention -> Linear(6)."""

    def __init__(self, action_embedding, feature, hidden):
        super().__init__()
        self.embedding = nn.Embedding(8, action_embedding)
        self.lstm = nn.LSTMCell(action_embedding + feature, hidden)
        self.attention_layer = SoftDotAttention(hidden)
        self.decoder2action = nn.Linear(hidden, 6)

    def forward(self, action, feature, h, c, ctx, mask):
        h1, c1 = self.lstm(torch.cat((self.embedding(action), feature), 1), (h, c))
        return self.decoder2action(self.attention_layer(h1, ctx, mask))


def randomize(module, seed):
    torch.manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.uniform_(-0.5, 0.5)


def import_snapshots(tmp, source, prefix, args, encoder, decoder, seeds):
    """Seeded random weights, saved as <prefix>_enc_iter_100 / <prefix>_dec_iter_100 (the
    decoder in the legacy pre-1.6 format the reference code bases' own era wrote), imported
    into runs/<prefix>; returns the run directory."""
    randomize(encoder, seeds[0])
    randomize(decoder, seeds[1])
    enc = os.path.join(tmp, prefix + "_enc_iter_100")
    dec = os.path.join(tmp, prefix + "_dec_iter_100")
    torch.save(encoder.state_dict(), enc)
    torch.save(decoder.state_dict(), dec, _use_new_zipfile_serialization=False)
    out = os.path.join(tmp, "runs", prefix)
    run([vln_import, "--from", source, enc, dec] + args + ["--out", out])
    return out


def check_error(args, *needles):
    done = run(args, expect=2)
    for needle in needles:
        if needle not in done.stderr:
            fail("error of %s lacks %r:\n%s" % (" ".join(args), needle, done.stderr))


def seq2seq_case(tmp, data):
    args = recipe_args("seq2seq_quick.json", data)
    shapes = json.loads(run([vln_import, "--from", "seq2seq"] + args + ["--print-shapes"]).stdout)
    vocab = shapes["encoder"]["embedding.weight"][0]
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    action = shapes["decoder"]["embedding.weight"][1]
    feature = shapes["decoder"]["lstm.weight_ih"][1] - action
    encoder = EncoderLSTM(vocab, shapes["encoder"]["embedding.weight"][1], hidden)
    decoder = AttnDecoderLSTM(action, feature, hidden)
    out = import_snapshots(tmp, "seq2seq", "s2s", args, encoder, decoder, (1, 2))

    torch.manual_seed(3)
    tokens = torch.randint(1, vocab, (3, 5))
    lengths = torch.tensor([5, 3, 1])
    for i, n in enumerate(lengths.tolist()):
        tokens[i, n:] = 0
    prev = torch.tensor([6, 0, 4])
    feat = torch.rand(3, feature)
    with torch.no_grad():
        ctx, h0, c0 = encoder(tokens, lengths)
        mask = torch.arange(ctx.size(1)).unsqueeze(0) >= lengths.unsqueeze(1)
        expected = decoder(prev, feat, h0, c0, ctx, mask)
    probe = os.path.join(tmp, "probe.json")
    with open(probe, "w") as f:
        json.dump({"tokens": tokens.tolist(), "lengths": lengths.tolist(),
                   "prev_action": prev.tolist(), "feature": feat.tolist()}, f)
    got = torch.tensor(json.loads(run([vln_import, "--out", out, "--probe-step",
                                       probe]).stdout)["logits"], dtype=torch.float64)
    diff = (got - expected.double()).abs().max().item()
    if diff > 1e-5:
        fail("seq2seq logits differ by %g:\nvln %s\nreference %s" % (diff, got, expected))
    if got.abs().max().item() < 1e-3:
        fail("logits are all ~0: the comparison would not catch a wrong import")
    run([vln_eval, "--run", out, "--split", "val_seen"])
    if not os.path.exists(os.path.join(out, "results_val_seen.json")):
        fail("vln_eval --run wrote no results for the imported run")
    print("seq2seq: logits equal the reference forward pass (max diff %.2g); decoded" % diff)
    error_cases(tmp, args, encoder, decoder)


def error_cases(tmp, args, encoder, decoder):
    enc = os.path.join(tmp, "s2s_enc_iter_100")
    bad = os.path.join(tmp, "bad_dec")
    base = decoder.state_dict()

    def attempt(state, name, *needles):
        torch.save(state, bad)
        check_error([vln_import, "--from", "seq2seq", enc, bad] + args +
                    ["--out", os.path.join(tmp, "runs", name)], bad, *needles)
        if os.path.exists(os.path.join(tmp, "runs", name, "checkpoints")):
            fail(name + ": a refused import wrote a checkpoint")

    missing = {k: v for k, v in base.items() if k != "lstm.bias_hh"}
    attempt(missing, "missing", "decoder.lstm.bias_hh", "missing")
    attempt(dict(base, **{"extra.weight": torch.zeros(2)}), "extra", "extra.weight",
            "unexpected tensor")
    shaped = dict(base)
    shaped["decoder2action.weight"] = torch.zeros(5, base["decoder2action.weight"].shape[1])
    attempt(shaped, "shape", "decoder2action.weight", "shape [5, ")
    check_error([vln_import, "--from", "seq2seq", enc] + args + ["--out",
                os.path.join(tmp, "runs", "one")], "expected two files")
    print("seq2seq: missing, extra and mis-shaped tensors are refused naming them")


def random_state(shapes, seed):
    torch.manual_seed(seed)
    return {name: torch.rand(size) - 0.5 for name, size in shapes.items()}


class EltwiseProdScoring(nn.Module):
    """Speaker-Follower's candidate scoring: linear_out(W_h h * W_a a_k) per candidate."""

    def __init__(self, h_dim, a_dim, dot_dim):
        super().__init__()
        self.linear_in_h = nn.Linear(h_dim, dot_dim)
        self.linear_in_a = nn.Linear(a_dim, dot_dim)
        self.linear_out = nn.Linear(dot_dim, 1)

    def forward(self, h, actions):
        return self.linear_out(self.linear_in_h(h).unsqueeze(1) * self.linear_in_a(actions)).squeeze(2)


class FollowerDecoder(nn.Module):
    """Speaker-Follower's panoramic AttnDecoderLSTM (digest 5.2): attention over the panorama
    with h_{t-1}, LSTMCell([u_{t-1} ; attended view]), attention over the instruction, scoring
    of the candidates."""

    def __init__(self, row, hidden, dot):
        super().__init__()
        self.visual_attention_layer = VisualSoftDotAttention(hidden, row, dot)
        self.lstm = nn.LSTMCell(2 * row, hidden)
        self.attention_layer = SoftDotAttention(hidden)
        self.decoder2action = EltwiseProdScoring(hidden, row, dot)

    def forward(self, prev_action, panorama, actions, h, c, ctx, mask):
        view = self.visual_attention_layer(h, panorama)
        h1, c1 = self.lstm(torch.cat((prev_action, view), 1), (h, c))
        return self.decoder2action(self.attention_layer(h1, ctx, mask), actions)


def instruction(vocab, seed):
    torch.manual_seed(seed)
    tokens = torch.randint(1, vocab, (3, 5))
    lengths = torch.tensor([5, 3, 2])
    for i, n in enumerate(lengths.tolist()):
        tokens[i, n:] = 0
    mask = torch.arange(tokens.size(1)).unsqueeze(0) >= lengths.unsqueeze(1)
    return tokens, lengths, mask


def check_first_step(tmp, out, name, encoder, decoder, vocab, seed, make_step):
    """The imported run's first decoder step after encoding a seeded instruction equals the
    reference modules' (the step inputs, in the decoder's argument order, from make_step), and
    the run decodes; returns the largest difference."""
    tokens, lengths, mask = instruction(vocab, seed)
    step = make_step()
    with torch.no_grad():
        ctx, h0, c0 = encoder(tokens, lengths)
        expected = decoder(*step.values(), h0, c0, ctx, mask)
    diff = compare_probe(tmp, out, dict(tokens=tokens, lengths=lengths, **step), expected, name)
    run([vln_eval, "--run", out, "--split", "val_seen"])
    return diff


def follower_case(tmp, data):
    args = recipe_args("follower_quick.json", data)
    shapes = json.loads(run([vln_import, "--from", "speaker_follower"] + args +
                            ["--print-shapes"]).stdout)
    for name in ("decoder2action.linear_in_h.weight", "visual_attention_layer.linear_in_v.bias"):
        if name not in shapes["decoder"]:
            fail("follower decoder lacks the reference name " + name)
    vocab, embedding = shapes["encoder"]["embedding.weight"]
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    dot, row = shapes["decoder"]["visual_attention_layer.linear_in_v.weight"]
    encoder, decoder = EncoderLSTM(vocab, embedding, hidden), FollowerDecoder(row, hidden, dot)
    out = import_snapshots(tmp, "speaker_follower", "follower", args, encoder, decoder, (4, 5))
    diff = check_first_step(tmp, out, "follower", encoder, decoder, vocab, 31, lambda: {
        "prev_action": torch.rand(3, row) - 0.5, "panorama": torch.rand(3, 36, row) - 0.5,
        "actions": torch.rand(3, 4, row) - 0.5})
    print("speaker_follower: follower snapshots imported; first-step logits equal the reference "
          "forward pass (max diff %.2g); decoded" % diff)


class EnvDropEncoder(EncoderLSTM):
    """EnvDrop's EncoderLSTM (digest 6.2): bidirectional, hidden/2 per direction, packed;
    decoder_init = tanh(encoder2decoder(max over time of the context)) (subout max),
    c_0 = [c_bwd ; c_fwd]."""

    def __init__(self, vocab, embedding, hidden):
        super().__init__(vocab, embedding, hidden, bidirectional=True)

    def forward(self, tokens, lengths):
        ctx, _, c = self.run(tokens, lengths)
        return ctx, torch.tanh(self.encoder2decoder(ctx.max(1)[0])), torch.cat((c[-1], c[-2]), 1)


class EnvDropDecoder(nn.Module):
    """EnvDrop's AttnDecoderLSTM: a~ = tanh(Linear(angle)); view attention with h~_{t-1} (the
    weighted rows); LSTMCell([a~ ; f~]) from (h~_{t-1}, c); attention over the instruction;
    candidate logits = the unnormalised attention scores."""

    def __init__(self, action_embedding, row, hidden, angle):
        super().__init__()
        self.embedding = nn.Sequential(nn.Linear(angle, action_embedding), nn.Tanh())
        self.lstm = nn.LSTMCell(action_embedding + row, hidden)
        self.feat_att_layer = EnvDropAttention(hidden, row)
        self.attention_layer = EnvDropAttention(hidden, hidden)
        self.candidate_att_layer = EnvDropAttention(hidden, row)

    def forward(self, angle_input, views, candidates, h_tilde, c, ctx, mask):
        weights = torch.softmax(torch.bmm(views, self.feat_att_layer.linear_in(h_tilde).unsqueeze(2))
                                .squeeze(2), 1)
        view = torch.bmm(weights.unsqueeze(1), views).squeeze(1)
        h1, c1 = self.lstm(torch.cat((self.embedding(angle_input), view), 1), (h_tilde, c))
        h_next = self.attention_layer(h1, ctx, mask)
        query = self.candidate_att_layer.linear_in(h_next).unsqueeze(2)
        return torch.bmm(candidates, query).squeeze(2)


def envdrop_checkpoint(states):
    """EnvDrop's checkpoint layout (agent.py / speaker.py save): per part its epoch, state dict
    and optimiser state."""
    return {part: {"epoch": 1234, "state_dict": state,
                   "optimizer": {"state": {}, "param_groups": [{"lr": 1e-4}]}}
            for part, state in states.items()}


def envdrop_case(tmp, data):
    args = recipe_args("envdrop_il_quick.json", data)
    shapes = json.loads(run([vln_import, "--from", "envdrop"] + args + ["--print-shapes"]).stdout)
    if "lstm.weight_ih_l0_reverse" not in shapes["encoder"]:
        fail("envdrop encoder lacks the bidirectional LSTM's reverse weights")
    vocab, embedding = shapes["encoder"]["embedding.weight"]
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    action_embedding, angle = shapes["decoder"]["embedding.0.weight"]
    row = shapes["decoder"]["feat_att_layer.linear_in.weight"][0]
    encoder = EnvDropEncoder(vocab, embedding, hidden)
    decoder = EnvDropDecoder(action_embedding, row, hidden, angle)
    randomize(encoder, 6)
    randomize(decoder, 7)
    checkpoint = envdrop_checkpoint({"encoder": encoder.state_dict(),
                                     "decoder": decoder.state_dict(),
                                     "critic": random_state(shapes["critic"], 8)})
    path = os.path.join(tmp, "best_val_unseen")
    torch.save(checkpoint, path)
    out = os.path.join(tmp, "runs", "envdrop")
    run([vln_import, "--from", "envdrop", path] + args + ["--out", out])
    diff = check_first_step(tmp, out, "envdrop listener", encoder, decoder, vocab, 32, lambda: {
        "angle_input": torch.rand(3, angle) - 0.5, "views": torch.rand(3, 36, row) - 0.5,
        "candidates": torch.rand(3, 4, row) - 0.5})
    del checkpoint["critic"]
    torch.save(checkpoint, path)
    check_error([vln_import, "--from", "envdrop", path] + args +
                ["--out", os.path.join(tmp, "runs", "nocritic")], "critic", "missing")
    print("envdrop: state_dict checkpoint imported; first-step logits equal the reference "
          "forward pass (max diff %.2g); decoded; a missing part is refused" % diff)


class VisualSoftDotAttention(nn.Module):
    """Speaker-Follower's attention over the panorama: scores <W_v v, W_h h>, weighted views."""

    def __init__(self, h_dim, v_dim, dot_dim):
        super().__init__()
        self.linear_in_h = nn.Linear(h_dim, dot_dim)
        self.linear_in_v = nn.Linear(v_dim, dot_dim)

    def forward(self, h, views):
        scores = (self.linear_in_v(views) * self.linear_in_h(h).unsqueeze(1)).sum(2)
        return torch.bmm(torch.softmax(scores, 1).unsqueeze(1), views).squeeze(1)


class SpeakerEncoderLSTM(nn.Module):
    """Speaker-Follower's speaker encoder (digest 5.3): per route step, attention over the
    panorama with h_{t-1}, LSTMCell([action ; attended view]), encoder2decoder."""

    def __init__(self, row, hidden, dot):
        super().__init__()
        self.visual_attention_layer = VisualSoftDotAttention(hidden, row, dot)
        self.lstm = nn.LSTMCell(2 * row, hidden)
        self.encoder2decoder = nn.Linear(hidden, hidden)

    def forward(self, actions, panorama):
        h = c = torch.zeros(actions.size(0), self.lstm.hidden_size)
        states = []
        for t in range(actions.size(1)):
            view = self.visual_attention_layer(h, panorama[:, t])
            h, c = self.lstm(torch.cat((actions[:, t], view), 1), (h, c))
            states.append(h)
        return torch.stack(states, 1), torch.tanh(self.encoder2decoder(h)), c


class SpeakerDecoderLSTM(nn.Module):
    """Speaker-Follower's speaker decoder: embedding, LSTMCell, attention over the route,
    decoder2action onto the vocabulary."""

    def __init__(self, vocab, embedding, hidden):
        super().__init__()
        self.embedding = nn.Embedding(vocab, embedding)
        self.lstm = nn.LSTMCell(embedding, hidden)
        self.attention_layer = SoftDotAttention(hidden)
        self.decoder2action = nn.Linear(hidden, vocab)

    def forward(self, words, h, c, ctx, mask):
        logits = []
        for t in range(words.size(1)):
            h, c = self.lstm(self.embedding(words[:, t]), (h, c))
            logits.append(self.decoder2action(self.attention_layer(h, ctx, mask)))
        return torch.stack(logits, 1)


class EnvDropAttention(nn.Module):
    """EnvDrop's SoftDotAttention(query_dim, ctx_dim): no biases, h~ = tanh(W[weighted ; h])."""

    def __init__(self, query, ctx):
        super().__init__()
        self.linear_in = nn.Linear(query, ctx, bias=False)
        self.linear_out = nn.Linear(query + ctx, query, bias=False)

    def forward(self, h, context, mask=None):
        attn = torch.bmm(context, self.linear_in(h).unsqueeze(2)).squeeze(2)
        if mask is not None:
            attn = attn.masked_fill(mask, -float("inf"))
        weighted = torch.bmm(torch.softmax(attn, 1).unsqueeze(1), context).squeeze(1)
        return torch.tanh(self.linear_out(torch.cat((weighted, h), 1)))


class EnvDropSpeakerEncoder(nn.Module):
    """EnvDrop's speaker encoder (digest 6.4): BiLSTM over the route's candidate rows, attention
    over the views per step, a second BiLSTM."""

    def __init__(self, row, hidden):
        super().__init__()
        self.lstm = nn.LSTM(row, hidden // 2, 1, batch_first=True, bidirectional=True)
        self.attention_layer = EnvDropAttention(hidden, row)
        self.post_lstm = nn.LSTM(hidden, hidden // 2, 1, batch_first=True, bidirectional=True)

    def forward(self, candidates, views):
        ctx, _ = self.lstm(candidates)
        b, t, hidden = ctx.shape
        x = self.attention_layer(ctx.reshape(b * t, hidden), views.reshape(b * t, views.size(2), -1))
        x, _ = self.post_lstm(x.view(b, t, hidden))
        return x


class EnvDropSpeakerDecoder(nn.Module):
    """EnvDrop's speaker decoder: embedding, nn.LSTM, attention over the route, projection; its
    baseline_projection is saved but never called."""

    def __init__(self, vocab, embedding, hidden):
        super().__init__()
        self.embedding = nn.Embedding(vocab, embedding, padding_idx=0)
        self.lstm = nn.LSTM(embedding, hidden, batch_first=True)
        self.attention_layer = EnvDropAttention(hidden, hidden)
        self.projection = nn.Linear(hidden, vocab)
        self.baseline_projection = nn.Sequential(nn.Linear(hidden, 128), nn.ReLU(),
                                                 nn.Dropout(0.5), nn.Linear(128, 1))

    def forward(self, words, ctx):
        x, _ = self.lstm(self.embedding(words))
        b, n, hidden = x.shape
        context = ctx.unsqueeze(1).expand(-1, n, -1, -1).reshape(b * n, ctx.size(1), hidden)
        return self.projection(self.attention_layer(x.reshape(b * n, hidden), context).view(b, n, -1))


def compare_probe(tmp, out, inputs, expected, name):
    probe = os.path.join(tmp, name + "_probe.json")
    with open(probe, "w") as f:
        json.dump({k: v.tolist() for k, v in inputs.items()}, f)
    got = torch.tensor(json.loads(run([vln_import, "--out", out, "--probe-step",
                                       probe]).stdout)["logits"], dtype=torch.float64)
    if got.shape != expected.shape:
        fail("%s logits have shape %s, the reference's %s" % (name, tuple(got.shape),
                                                               tuple(expected.shape)))
    diff = (got - expected.double()).abs().max().item()
    if diff > 1e-5:
        fail("%s logits differ by %g" % (name, diff))
    if got.abs().max().item() < 1e-3:
        fail(name + " logits are all ~0: the comparison would not catch a wrong import")
    return diff


def sf_speaker_case(tmp, data):
    args = recipe_args("speaker_quick.json", data)
    shapes = json.loads(run([vln_import, "--from", "speaker_follower"] + args +
                            ["--print-shapes"]).stdout)
    vocab, embedding = shapes["decoder"]["embedding.weight"]
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    dot, row = shapes["encoder"]["visual_attention_layer.linear_in_v.weight"]
    encoder = SpeakerEncoderLSTM(row, hidden, dot)
    decoder = SpeakerDecoderLSTM(vocab, embedding, hidden)
    out = import_snapshots(tmp, "speaker_follower", "sf_speaker", args, encoder, decoder, (11, 12))
    # Routes of one length: the reference steps every route to the batch's longest.
    torch.manual_seed(13)
    inputs = {"panorama": torch.rand(2, 3, 36, row) - 0.5, "actions": torch.rand(2, 3, row) - 0.5,
              "mask": torch.ones(2, 3, dtype=torch.long),
              "words": torch.randint(1, vocab, (2, 5))}
    with torch.no_grad():
        ctx, h0, c0 = encoder(inputs["actions"], inputs["panorama"])
        expected = decoder(inputs["words"], h0, c0, ctx, torch.zeros(2, 3, dtype=torch.bool))
    diff = compare_probe(tmp, out, inputs, expected, "speaker_follower speaker")
    run([vln_eval, "--run", out, "--split", "val_seen"])
    print("speaker_follower: speaker snapshots imported; teacher-forced logits equal the "
          "reference forward pass (max diff %.2g); decoded" % diff)


def envdrop_speaker_case(tmp, data):
    args = recipe_args("envdrop_speaker_quick.json", data)
    shapes = json.loads(run([vln_import, "--from", "envdrop"] + args + ["--print-shapes"]).stdout)
    if "critic" in shapes:
        fail("an EnvDrop speaker checkpoint has no critic")
    vocab, embedding = shapes["decoder"]["embedding.weight"]
    hidden = shapes["decoder"]["attention_layer.linear_in.weight"][0]
    row = shapes["encoder"]["lstm.weight_ih_l0"][1]
    encoder = EnvDropSpeakerEncoder(row, hidden)
    decoder = EnvDropSpeakerDecoder(vocab, embedding, hidden)
    randomize(encoder, 21)
    randomize(decoder, 22)
    checkpoint = envdrop_checkpoint({"encoder": encoder.state_dict(),
                                     "decoder": decoder.state_dict()})
    path = os.path.join(tmp, "best_val_unseen_bleu")
    torch.save(checkpoint, path)
    out = os.path.join(tmp, "runs", "envdrop_speaker")
    run([vln_import, "--from", "envdrop", path] + args + ["--out", out])
    torch.manual_seed(23)
    inputs = {"candidates": torch.rand(2, 3, row) - 0.5, "views": torch.rand(2, 3, 36, row) - 0.5,
              "lengths": torch.tensor([3, 3]), "words": torch.randint(1, vocab, (2, 4))}
    with torch.no_grad():
        expected = decoder(inputs["words"], encoder(inputs["candidates"], inputs["views"]))
    diff = compare_probe(tmp, out, inputs, expected, "envdrop speaker")
    run([vln_eval, "--run", out, "--split", "val_seen"])
    del checkpoint["decoder"]["state_dict"]["projection.bias"]
    torch.save(checkpoint, path)
    check_error([vln_import, "--from", "envdrop", path] + args +
                ["--out", os.path.join(tmp, "runs", "nobias")], "decoder.projection.bias",
                "missing")
    print("envdrop: speaker checkpoint imported; teacher-forced logits equal the reference "
          "forward pass (max diff %.2g); decoded; a missing tensor is refused" % diff)


def main():
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "world")
        run([vln_world, "build", "--preset", "tiny", "--seed", "1", "--out", data,
             "--no-progress"])
        seq2seq_case(tmp, data)
        follower_case(tmp, data)
        envdrop_case(tmp, data)
        sf_speaker_case(tmp, data)
        envdrop_speaker_case(tmp, data)


main()
