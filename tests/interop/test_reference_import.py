"""vln_import on checkpoints laid out as each reference code base saves them (reference digest 9:
tensor names, file and checkpoint layouts, vocabularies), written here by python3-torch from
modules with the reference parameter names (seeded random weights, tiny sizes), each imported
with the reference's own vocabulary file:
  - MatterSim's Seq2Seq with a 331-line build_vocab file (no <BOS>), Speaker-Follower's follower
    and speaker with the same file (the speaker's start token is id 3, the word there), EnvDrop's
    listener and speaker with it (EnvDrop's Tokenizer appends <BOS>: 332 rows);
  - each import's forward pass on instruction texts (encoded here as the reference encodes them
    with that file, and by vln with the run's tokenizer) equals a Python re-implementation of
    the reference forward pass; the speakers' greedy instructions equal the reference decoding
    rules (Speaker-Follower: from id 3, nothing masked; EnvDrop: only <UNK> masked, shrink);
  - a vocabulary that does not belong to the checkpoint, hostile files (a global that is not a
    tensor's, a plain pickle, NaN weights) and missing, extra or mis-shaped tensors are refused
    (exit 2) naming them; float64 weights import;
  - vln_import --print-shapes of the five *_r2r_reference recipes equals digest 9's listing.
Usage: test_reference_import.py BUILD_DIR REPO_DIR. Exit 77 (skipped) without torch."""
import base64
import collections
import json
import os
import pickle
import re
import string
import subprocess
import sys
import tempfile

try:
    import numpy as np
    import torch
    import torch.nn as nn
except ImportError:
    print("SKIP: python3-torch is not installed for " + sys.executable)
    sys.exit(77)

build, repo = sys.argv[1], sys.argv[2]
vln_import = os.path.join(build, "bin", "vln_import")
vln_world = os.path.join(build, "bin", "vln_world")
vln_eval = os.path.join(build, "bin", "vln_eval")
SMALL = ["model.hidden=16", "model.word_embedding=8", "model.dropout=0.5", "train.batch_size=4"]
VOCAB_LINES = 331  # the MatterSim-style file of these tests (digest 9: no <BOS>)
PAD, UNK, EOS = 0, 1, 2


def fail(message):
    print("FAIL: " + message)
    sys.exit(1)


def run(args, expect=0):
    done = subprocess.run(args, capture_output=True, text=True)
    if done.returncode != expect:
        fail("%s: exit %d (expected %d)\n%s%s" % (" ".join(args), done.returncode, expect,
                                                   done.stdout, done.stderr))
    return done


def check_error(args, *needles):
    done = run(args, expect=2)
    for needle in needles:
        if needle not in done.stderr:
            fail("error of %s lacks %r:\n%s" % (" ".join(args), needle, done.stderr))


# ---- The reference tokenisation (digest 2.4) and vocabularies -------------------------------

def split_sentence(sentence):
    """The R2R splitter: pieces of re.split(r'(\\W+)'), stripped and lower-cased; a
    punctuation-only piece becomes single characters unless it is all dots."""
    tokens = []
    for piece in re.split(r"(\W+)", sentence.strip()):
        piece = piece.strip().lower()
        if not piece:
            continue
        if all(c in string.punctuation for c in piece) and not all(c == "." for c in piece):
            tokens += list(piece)
        else:
            tokens.append(piece)
    return tokens


def build_vocab(instructions, lines):
    """MatterSim's build_vocab over the instructions (count >= 1 here, most_common order) after
    the three specials, padded with filler words to `lines` entries."""
    counts = collections.Counter()
    for text in instructions:
        counts.update(split_sentence(text))
    vocab = ["<PAD>", "<UNK>", "<EOS>"] + [w for w, _ in counts.most_common()]
    vocab = vocab[:lines]
    vocab += ["filler%d" % i for i in range(lines - len(vocab))]
    return vocab


def write_vocab(path, vocab):
    with open(path, "w") as f:
        f.write("".join(w + "\n" for w in vocab))
    return path


def word_ids(vocab, text):
    index = {w: i for i, w in enumerate(vocab)}
    return [index.get(w, UNK) for w in split_sentence(text)]


def encode_mattersim(vocab, text):
    """Seq2Seq's and Speaker-Follower's follower encoding: reversed words, EOS, 80 tokens."""
    return (word_ids(vocab, text)[::-1] + [EOS])[:80]


def encode_envdrop(vocab, text):
    """EnvDrop's: <BOS> (the id its Tokenizer appends) words <EOS>, the 80th forced to EOS."""
    ids = [len(vocab)] + word_ids(vocab, text) + [EOS]
    if len(ids) > 80:
        ids = ids[:80]
        ids[-1] = EOS
    return ids


def padded(rows):
    lengths = torch.tensor([len(r) for r in rows])
    tokens = torch.zeros(len(rows), int(lengths.max()), dtype=torch.long)
    for i, r in enumerate(rows):
        tokens[i, :len(r)] = torch.tensor(r)
    mask = torch.arange(tokens.size(1)).unsqueeze(0) >= lengths.unsqueeze(1)
    return tokens, lengths, mask


# ---- Reference modules (the digest's names and forward passes) ------------------------------

class EncoderLSTM(nn.Module):
    """MatterSim's Seq2Seq encoder (digest 4; Speaker-Follower keeps it): embedding, LSTM,
    encoder2decoder."""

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


class VisualSoftDotAttention(nn.Module):
    """Speaker-Follower's attention over the panorama: scores <W_v v, W_h h>, weighted views."""

    def __init__(self, h_dim, v_dim, dot_dim):
        super().__init__()
        self.linear_in_h = nn.Linear(h_dim, dot_dim)
        self.linear_in_v = nn.Linear(v_dim, dot_dim)

    def forward(self, h, views):
        scores = (self.linear_in_v(views) * self.linear_in_h(h).unsqueeze(1)).sum(2)
        return torch.bmm(torch.softmax(scores, 1).unsqueeze(1), views).squeeze(1)


class EltwiseProdScoring(nn.Module):
    """Speaker-Follower's candidate scoring: linear_out(W_h h * W_a a_k) per candidate."""

    def __init__(self, h_dim, a_dim, dot_dim):
        super().__init__()
        self.linear_in_h = nn.Linear(h_dim, dot_dim)
        self.linear_in_a = nn.Linear(a_dim, dot_dim)
        self.linear_out = nn.Linear(dot_dim, 1)

    def forward(self, h, actions):
        return self.linear_out(self.linear_in_h(h).unsqueeze(1) *
                               self.linear_in_a(actions)).squeeze(2)


class FollowerDecoder(nn.Module):
    """Speaker-Follower's panoramic AttnDecoderLSTM (digest 5.2, 9): visual_attention_layer over
    the panorama with h_{t-1}, LSTMCell([u_{t-1} ; view]), text_attention_layer over the
    instruction, decoder2action scoring of the candidates."""

    def __init__(self, row, hidden, dot):
        super().__init__()
        self.lstm = nn.LSTMCell(2 * row, hidden)
        self.visual_attention_layer = VisualSoftDotAttention(hidden, row, dot)
        self.text_attention_layer = SoftDotAttention(hidden)
        self.decoder2action = EltwiseProdScoring(hidden, row, dot)

    def forward(self, prev_action, panorama, actions, h, c, ctx, mask):
        view = self.visual_attention_layer(h, panorama)
        h1, c1 = self.lstm(torch.cat((prev_action, view), 1), (h, c))
        return self.decoder2action(self.text_attention_layer(h1, ctx, mask), actions)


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


class EnvDropEncoder(EncoderLSTM):
    """EnvDrop's EncoderLSTM (digest 6.2): bidirectional, hidden/2 per direction, packed;
    decoder_init = tanh(encoder2decoder(max over time of the context)), c_0 = [c_bwd ; c_fwd]."""

    def __init__(self, vocab, embedding, hidden):
        super().__init__(vocab, embedding, hidden, bidirectional=True)

    def forward(self, tokens, lengths):
        ctx, _, c = self.run(tokens, lengths)
        return ctx, torch.tanh(self.encoder2decoder(ctx.max(1)[0])), torch.cat((c[-1], c[-2]), 1)


class EnvDropDecoder(nn.Module):
    """EnvDrop's AttnDecoderLSTM: a~ = tanh(Linear(angle)); view attention with h~_{t-1} (the
    weighted rows); LSTMCell([a~ ; f~]); attention over the instruction; candidate logits = the
    unnormalised attention scores."""

    def __init__(self, action_embedding, row, hidden, angle):
        super().__init__()
        self.embedding = nn.Sequential(nn.Linear(angle, action_embedding), nn.Tanh())
        self.lstm = nn.LSTMCell(action_embedding + row, hidden)
        self.feat_att_layer = EnvDropAttention(hidden, row)
        self.attention_layer = EnvDropAttention(hidden, hidden)
        self.candidate_att_layer = EnvDropAttention(hidden, row)

    def forward(self, angle_input, views, candidates, h_tilde, c, ctx, mask):
        weights = torch.softmax(torch.bmm(views, self.feat_att_layer.linear_in(h_tilde)
                                          .unsqueeze(2)).squeeze(2), 1)
        view = torch.bmm(weights.unsqueeze(1), views).squeeze(1)
        h1, c1 = self.lstm(torch.cat((self.embedding(angle_input), view), 1), (h_tilde, c))
        h_next = self.attention_layer(h1, ctx, mask)
        query = self.candidate_att_layer.linear_in(h_next).unsqueeze(2)
        return torch.bmm(candidates, query).squeeze(2)


class Critic(nn.Module):
    def __init__(self, hidden):
        super().__init__()
        self.state2value = nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU(), nn.Dropout(0.5),
                                         nn.Linear(hidden, 1))


class SpeakerEncoderLSTM(nn.Module):
    """Speaker-Follower's speaker encoder (digest 5.3): per route step attention over the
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

    def step(self, word, h, c, ctx, mask):
        h, c = self.lstm(self.embedding(word), (h, c))
        return self.decoder2action(self.attention_layer(h, ctx, mask)), h, c

    def forward(self, words, h, c, ctx, mask):
        logits = []
        for t in range(words.size(1)):
            out, h, c = self.step(words[:, t], h, c, ctx, mask)
            logits.append(out)
        return torch.stack(logits, 1)

    def greedy(self, h, c, ctx, mask, start, limit):
        """Speaker-Follower's argmax decoding: from `start` (vocab_bos_idx = 3), nothing masked,
        the words up to <EOS>, at most `limit` tokens (decode_sentence(break_on_eos=True))."""
        word = torch.full((h.size(0),), start, dtype=torch.long)
        rows = [[] for _ in range(h.size(0))]
        ended = [False] * h.size(0)
        for _ in range(limit):
            logits, h, c = self.step(word, h, c, ctx, mask)
            word = logits.argmax(1)
            for i, w in enumerate(word.tolist()):
                if not ended[i]:
                    if w == EOS:
                        ended[i] = True
                    else:
                        rows[i].append(w)
        return rows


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
        x = self.attention_layer(ctx.reshape(b * t, hidden),
                                 views.reshape(b * t, views.size(2), -1))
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

    def attended(self, words, ctx, state=None):
        """The attention output the projection reads, [b * n, hidden], and the LSTM state."""
        x, state = self.lstm(self.embedding(words), state)
        b, n, hidden = x.shape
        context = ctx.unsqueeze(1).expand(-1, n, -1, -1).reshape(b * n, ctx.size(1), hidden)
        return self.attention_layer(x.reshape(b * n, hidden), context), state

    def forward(self, words, ctx, state=None):
        attended, state = self.attended(words, ctx, state)
        return self.projection(attended).view(words.size(0), words.size(1), -1), state

    def infer_batch(self, ctx, bos, limit=120):
        """EnvDrop's greedy infer_batch and shrink: from <BOS>, only <UNK> masked, until every
        row emitted <EOS> or `limit` words; then a leading <BOS> is dropped and each row cut at
        its first <EOS>, a row without one coming out empty."""
        word = torch.full((ctx.size(0), 1), bos, dtype=torch.long)
        state, words, ended = None, [], np.zeros(ctx.size(0), bool)
        for _ in range(limit):
            logits, state = self.forward(word, ctx, state)
            logits = logits.squeeze(1)
            logits[:, UNK] = -float("inf")
            word = logits.argmax(1)
            cpu = word.numpy().copy()
            cpu[ended] = PAD
            words.append(cpu)
            word = word.view(-1, 1)
            ended = np.logical_or(ended, cpu == EOS)
            if ended.all():
                break
        rows = []
        for inst in np.stack(words, 1).tolist():
            end = int(np.argmax(np.array(inst) == EOS))
            start = 1 if len(inst) > 1 and inst[0] == bos else 0
            rows.append(inst[start:end])
        return rows


# ---- Saving as the references save ----------------------------------------------------------

def randomize(module, seed):
    torch.manual_seed(seed)
    with torch.no_grad():
        for name, p in module.named_parameters():
            p.uniform_(-0.5, 0.5)
            if name.endswith("embedding.weight") and module.embedding.padding_idx is not None:
                p[0].zero_()  # nn.Embedding(padding_idx=0): the row stays zero in training


def train_two_iterations(modules, seed):
    """Two Adam steps (lr 1e-4, weight decay 5e-4, as the references) on a random loss: the
    weights and optimiser state a two-iteration reference run leaves; returns the optimiser."""
    torch.manual_seed(seed)
    params = [p for m in modules for p in m.parameters()]
    optimizer = torch.optim.Adam(params, lr=1e-4, weight_decay=5e-4)
    for _ in range(2):
        optimizer.zero_grad()
        sum((p * torch.randn_like(p)).sum() for p in params).backward()
        optimizer.step()
    return optimizer


def save_snapshots(tmp, prefix, encoder, decoder):
    """Seq2Seq / Speaker-Follower: one state dict per module, <prefix>_enc_iter_100 in the zip
    format and <prefix>_dec_iter_100 in the legacy format of the references' own era."""
    enc = os.path.join(tmp, prefix + "_enc_iter_100")
    dec = os.path.join(tmp, prefix + "_dec_iter_100")
    torch.save(encoder.state_dict(), enc)
    torch.save(decoder.state_dict(), dec, _use_new_zipfile_serialization=False)
    return enc, dec


def envdrop_checkpoint(path, parts, optimizers):
    """EnvDrop's layout (agent.py / speaker.py save): per part its epoch, state dict and
    optimiser state."""
    torch.save({name: {"epoch": 1234, "state_dict": module.state_dict(),
                       "optimizer": optimizers[name].state_dict()}
                for name, module in parts.items()}, path)
    return path


def probe(tmp, out, name, inputs):
    path = os.path.join(tmp, name + "_probe.json")
    with open(path, "w") as f:
        json.dump({k: (v.tolist() if torch.is_tensor(v) else v) for k, v in inputs.items()}, f)
    return json.loads(run([vln_import, "--out", out, "--probe-step", path]).stdout)


def compare_logits(tmp, out, name, inputs, expected):
    got = torch.tensor(probe(tmp, out, name, inputs)["logits"], dtype=torch.float64)
    if got.shape != expected.shape:
        fail("%s logits have shape %s, the reference's %s" % (name, tuple(got.shape),
                                                               tuple(expected.shape)))
    diff = (got - expected.double()).abs().max().item()
    if diff > 1e-5:
        fail("%s logits differ by %g" % (name, diff))
    if got.abs().max().item() < 1e-3:
        fail(name + " logits are all ~0: the comparison would not catch a wrong import")
    return diff


class Case:
    def __init__(self, tmp, data, vocab):
        self.tmp, self.data, self.vocab = tmp, data, vocab
        self.vocab_file = write_vocab(os.path.join(tmp, "train_vocab.txt"), vocab)
        with open(os.path.join(data, "R2R_val_seen.json")) as f:
            self.texts = [p["instructions"][0] for p in json.load(f)[:3]]

    def args(self, recipe, vocab_file=None, extra=()):
        out = ["--recipe", os.path.join(repo, "recipes", recipe), "--vocab",
               vocab_file or self.vocab_file, "--set", "data.dir=" + json.dumps(self.data)]
        for s in SMALL + list(extra):
            out += ["--set", s]
        return out

    def shapes(self, source, recipe):
        return json.loads(run([vln_import, "--from", source] + self.args(recipe) +
                              ["--print-shapes"]).stdout)

    def imported(self, source, files, recipe, name, extra=()):
        out = os.path.join(self.tmp, "runs", name)
        run([vln_import, "--from", source] + list(files) + self.args(recipe, extra=extra) +
            ["--out", out])
        run([vln_eval, "--run", out, "--split", "val_seen"])
        return out

    def refused(self, source, files, recipe, name, *needles, vocab_file=None):
        out = os.path.join(self.tmp, "runs", name)
        check_error([vln_import, "--from", source] + list(files) +
                    self.args(recipe, vocab_file) + ["--out", out], *needles)
        if os.path.exists(os.path.join(out, "checkpoints")):
            fail(name + ": a refused import wrote a checkpoint")


# ---- The five imports -----------------------------------------------------------------------

def seq2seq_case(case):
    shapes = case.shapes("seq2seq", "seq2seq_quick.json")
    vocab, embedding = shapes["encoder"]["embedding.weight"]
    if vocab != VOCAB_LINES:
        fail("seq2seq embedding rows %d: MatterSim's vocabulary has no <BOS> (expected %d)"
             % (vocab, VOCAB_LINES))
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    action = shapes["decoder"]["embedding.weight"][1]
    feature = shapes["decoder"]["lstm.weight_ih"][1] - action
    encoder, decoder = EncoderLSTM(vocab, embedding, hidden), AttnDecoderLSTM(action, feature,
                                                                              hidden)
    randomize(encoder, 1)
    randomize(decoder, 2)
    files = save_snapshots(case.tmp, "s2s", encoder, decoder)
    out = case.imported("seq2seq", files, "seq2seq_quick.json", "s2s")
    tokens, lengths, mask = padded([encode_mattersim(case.vocab, t) for t in case.texts])
    torch.manual_seed(3)
    step = {"prev_action": torch.tensor([6, 0, 4]), "feature": torch.rand(3, feature)}
    encoder.eval(), decoder.eval()
    with torch.no_grad():
        ctx, h0, c0 = encoder(tokens, lengths)
        expected = decoder(step["prev_action"], step["feature"], h0, c0, ctx, mask)
    diff = compare_logits(case.tmp, out, "seq2seq", dict(instruction=case.texts, **step),
                          expected)
    print("seq2seq: 331-line vocabulary, instruction texts give the reference logits "
          "(max diff %.2g); decoded" % diff)
    refusals(case, files, encoder, decoder)


def refusals(case, files, encoder, decoder):
    enc, dec = files
    # The checkpoint's 331 rows against a vln-style vocabulary (332 entries, <BOS> last).
    shifted = write_vocab(os.path.join(case.tmp, "vln_vocab.txt"), case.vocab + ["<BOS>"])
    case.refused("seq2seq", files, "seq2seq_quick.json", "bos_vocab", shifted, "<BOS>",
                 vocab_file=shifted)
    longer = write_vocab(os.path.join(case.tmp, "longer_vocab.txt"), case.vocab + ["extra"])
    case.refused("seq2seq", files, "seq2seq_quick.json", "longer_vocab", enc,
                 "embedding.weight", "331 rows",
                 longer, vocab_file=longer)
    without_vocab = [a for i, a in enumerate(case.args("seq2seq_quick.json")) if i not in (2, 3)]
    check_error([vln_import, "--from", "seq2seq"] + list(files) + without_vocab +
                ["--out", os.path.join(case.tmp, "runs", "novocab")], "--vocab", "required")
    bad = os.path.join(case.tmp, "bad_dec")
    base = decoder.state_dict()

    def attempt(state, name, *needles):
        torch.save(state, bad)
        case.refused("seq2seq", [enc, bad], "seq2seq_quick.json", name, bad, *needles)

    attempt({k: v for k, v in base.items() if k != "lstm.bias_hh"}, "missing",
            "decoder.lstm.bias_hh", "missing")
    attempt(dict(base, **{"extra.weight": torch.zeros(2)}), "extra", "extra.weight",
            "unexpected tensor")
    shaped = dict(base)
    shaped["decoder2action.weight"] = torch.zeros(5, base["decoder2action.weight"].shape[1])
    attempt(shaped, "shape", "decoder2action.weight", "shape [5, ")
    nan = dict(base)
    nan["decoder2action.bias"] = base["decoder2action.bias"].clone()
    nan["decoder2action.bias"][3] = float("nan")
    attempt(nan, "nan", "decoder2action.bias", "element 3", "finite")
    check_error([vln_import, "--from", "seq2seq", enc] + case.args("seq2seq_quick.json") +
                ["--out", os.path.join(case.tmp, "runs", "one")], "expected 2 files")
    # float64 weights (a model.double() run) are converted to float32 and import.
    torch.save({k: v.double() for k, v in base.items()}, bad)
    case.imported("seq2seq", [enc, bad], "seq2seq_quick.json", "float64")
    print("seq2seq: another vocabulary, no --vocab, missing, extra, mis-shaped and NaN tensors "
          "refused naming them; float64 imports")


def follower_case(case):
    shapes = case.shapes("speaker_follower", "follower_quick.json")
    for name in ("text_attention_layer.linear_in.weight",
                 "visual_attention_layer.linear_in_v.bias", "decoder2action.linear_in_h.weight"):
        if name not in shapes["decoder"]:
            fail("follower decoder lacks the reference name " + name)
    vocab, embedding = shapes["encoder"]["embedding.weight"]
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    dot, row = shapes["decoder"]["visual_attention_layer.linear_in_v.weight"]
    encoder, decoder = EncoderLSTM(vocab, embedding, hidden), FollowerDecoder(row, hidden, dot)
    randomize(encoder, 4)
    randomize(decoder, 5)
    files = save_snapshots(case.tmp, "follower", encoder, decoder)
    out = case.imported("speaker_follower", files, "follower_quick.json", "follower")
    tokens, lengths, mask = padded([encode_mattersim(case.vocab, t) for t in case.texts])
    torch.manual_seed(31)
    step = {"prev_action": torch.rand(3, row) - 0.5, "panorama": torch.rand(3, 36, row) - 0.5,
            "actions": torch.rand(3, 4, row) - 0.5}
    encoder.eval(), decoder.eval()
    with torch.no_grad():
        ctx, h0, c0 = encoder(tokens, lengths)
        expected = decoder(*step.values(), h0, c0, ctx, mask)
    diff = compare_logits(case.tmp, out, "follower", dict(instruction=case.texts, **step),
                          expected)
    print("speaker_follower: follower snapshots (text_attention_layer) imported; first-step "
          "logits equal the reference (max diff %.2g); decoded" % diff)


def envdrop_case(case):
    shapes = case.shapes("envdrop", "envdrop_il_quick.json")
    vocab, embedding = shapes["encoder"]["embedding.weight"]
    if vocab != VOCAB_LINES + 1:
        fail("EnvDrop embedding rows %d: its Tokenizer appends <BOS> (expected %d)"
             % (vocab, VOCAB_LINES + 1))
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    action_embedding, angle = shapes["decoder"]["embedding.0.weight"]
    row = shapes["decoder"]["feat_att_layer.linear_in.weight"][0]
    parts = {"encoder": EnvDropEncoder(vocab, embedding, hidden),
             "decoder": EnvDropDecoder(action_embedding, row, hidden, angle),
             "critic": Critic(hidden)}
    for i, m in enumerate(parts.values()):
        randomize(m, 6 + i)
    optimizers = {k: train_two_iterations([m], 9) for k, m in parts.items()}
    path = envdrop_checkpoint(os.path.join(case.tmp, "best_val_unseen"), parts, optimizers)
    out = case.imported("envdrop", [path], "envdrop_il_quick.json", "envdrop")
    tokens, lengths, mask = padded([encode_envdrop(case.vocab, t) for t in case.texts])
    torch.manual_seed(32)
    step = {"angle_input": torch.rand(3, angle) - 0.5, "views": torch.rand(3, 36, row) - 0.5,
            "candidates": torch.rand(3, 4, row) - 0.5}
    for m in parts.values():
        m.eval()
    with torch.no_grad():
        ctx, h0, c0 = parts["encoder"](tokens, lengths)
        expected = parts["decoder"](*step.values(), h0, c0, ctx, mask)
    diff = compare_logits(case.tmp, out, "envdrop listener",
                          dict(instruction=case.texts, **step), expected)
    # A vocabulary that holds <BOS> cannot be EnvDrop's (its Tokenizer asserts it appends it).
    with_bos = write_vocab(os.path.join(case.tmp, "envdrop_bos.txt"), case.vocab + ["<BOS>"])
    case.refused("envdrop", [path], "envdrop_il_quick.json", "envdrop_bos", with_bos, "<BOS>",
                 vocab_file=with_bos)
    hostile_files(case, parts, optimizers)
    print("envdrop: listener checkpoint (with Adam state after two steps) imported; first-step "
          "logits equal the reference (max diff %.2g); decoded; a vocabulary with <BOS> and "
          "hostile files refused" % diff)


class Shell:
    """An object whose unpickling would run a shell command (what torch.load without
    weights_only would do): vln must refuse the file and run nothing."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, ("touch " + self.marker,))


def hostile_files(case, parts, optimizers):
    marker = os.path.join(case.tmp, "pwned")
    evil = os.path.join(case.tmp, "evil_checkpoint")
    checkpoint = {name: {"epoch": 1, "state_dict": m.state_dict(),
                         "optimizer": optimizers[name].state_dict()} for name, m in parts.items()}
    checkpoint["encoder"]["optimizer"] = Shell(marker)
    torch.save(checkpoint, evil)
    # os.system pickles as posix.system on Linux.
    case.refused("envdrop", [evil], "envdrop_il_quick.json", "evil", evil, "system",
                 "encoder.optimizer", "weights_only")
    checkpoint["encoder"]["optimizer"] = optimizers["encoder"].state_dict()
    checkpoint["critic"]["epoch"] = Shell(marker)
    torch.save(checkpoint, evil, _use_new_zipfile_serialization=False)
    case.refused("envdrop", [evil], "envdrop_il_quick.json", "evil_legacy", "system",
                 "critic.epoch")
    if os.path.exists(marker):
        fail("a hostile checkpoint ran its command")
    plain = os.path.join(case.tmp, "plain.pkl")
    with open(plain, "wb") as f:
        pickle.dump({"encoder": {"state_dict": {}}}, f, protocol=4)
    case.refused("envdrop", [plain], "envdrop_il_quick.json", "plain", plain, "plain pickle")


def sf_speaker_case(case):
    shapes = case.shapes("speaker_follower", "speaker_quick.json")
    vocab, embedding = shapes["decoder"]["embedding.weight"]
    if vocab != VOCAB_LINES:
        fail("Speaker-Follower speaker rows %d, expected the file's %d" % (vocab, VOCAB_LINES))
    hidden = shapes["encoder"]["encoder2decoder.weight"][0]
    dot, row = shapes["encoder"]["visual_attention_layer.linear_in_v.weight"]
    encoder = SpeakerEncoderLSTM(row, hidden, dot)
    decoder = SpeakerDecoderLSTM(vocab, embedding, hidden)
    randomize(encoder, 11)
    randomize(decoder, 12)
    with torch.no_grad():  # some instructions end early, others run to the length limit
        decoder.decoder2action.bias[EOS] += 0.8
    files = save_snapshots(case.tmp, "sf_speaker", encoder, decoder)
    out = case.imported("speaker_follower", files, "speaker_quick.json", "sf_speaker")
    torch.manual_seed(13)
    batch = 6
    route = {"panorama": torch.rand(batch, 3, 36, row) - 0.5,
             "actions": torch.rand(batch, 3, row) - 0.5,
             "mask": torch.ones(batch, 3, dtype=torch.long)}
    words = torch.randint(1, vocab, (batch, 5))
    no_mask = torch.zeros(batch, 3, dtype=torch.bool)
    encoder.eval(), decoder.eval()
    with torch.no_grad():
        ctx, h0, c0 = encoder(route["actions"], route["panorama"])
        expected = decoder(words, h0, c0, ctx, no_mask)
        reference = decoder.greedy(h0, c0, ctx, no_mask, start=3, limit=80)
    diff = compare_logits(case.tmp, out, "speaker_follower speaker", dict(words=words, **route),
                          expected)
    got = probe(case.tmp, out, "sf_decode", dict(decode=True, **route))["tokens"]
    want = [[case.vocab[i] for i in row_ids] for row_ids in reference]
    if got != want:
        fail("Speaker-Follower speaker's greedy instructions differ:\nvln %s\nreference %s"
             % (got, want))
    lengths = sorted(len(r) for r in want)
    if lengths[0] == lengths[-1]:
        fail("every greedy instruction has length %d: the case would not show the EOS rule"
             % lengths[0])
    print("speaker_follower: speaker imported; teacher-forced logits equal the reference (max "
          "diff %.2g); greedy from id 3 ('%s') gives the reference's %d instructions (lengths "
          "%d..%d)" % (diff, case.vocab[3], len(want), lengths[0], lengths[-1]))


def greedy_without_eos(decoder, ctx, bos, limit):
    """The greedy rows with <UNK> and <EOS> masked: per step the attention output [b, hidden]
    and the margin by which <EOS> loses [b]."""
    word = torch.full((ctx.size(0), 1), bos, dtype=torch.long)
    state, attended, margins = None, [], []
    for _ in range(limit):
        h, state = decoder.attended(word, ctx, state)
        logits = decoder.projection(h)
        logits[:, UNK] = -float("inf")
        eos = logits[:, EOS].clone()
        logits[:, EOS] = -float("inf")
        best, word = logits.max(1)
        attended.append(h)
        margins.append((best - eos).tolist())
        word = word.view(-1, 1)
    return attended, list(zip(*margins))


def make_some_rows_end(decoder, ctx, bos, limit=120):
    """Sets the <EOS> row of the projection so that some rows end after a few words and the
    others never within `limit` (the case EnvDrop's shrink empties). <EOS> is made likelier as
    the decoder's state drifts from its first step, then its bias is set in the middle of the
    widest gap between the margins by which it loses that splits the rows so: far from any tie,
    so that vln and the reference choose the same words. The words chosen before <EOS> are
    unchanged by both."""
    attended, _ = greedy_without_eos(decoder, ctx, bos, 6)
    drift = (attended[5] - attended[0]).mean(0)
    decoder.projection.weight[EOS] += 3.0 * drift / drift.dot(drift)
    _, per_row = greedy_without_eos(decoder, ctx, bos, limit)
    candidates = sorted({m for row in per_row for m in row})
    best_gap, best_bias = 0.0, None
    for low, high in zip(candidates, candidates[1:]):
        bias = (low + high) / 2
        ends = [next((t for t, m in enumerate(row) if m < bias), None) for row in per_row]
        if any(t is None for t in ends) and any(t is not None and t >= 2 for t in ends):
            if high - low > best_gap:
                best_gap, best_bias = high - low, bias
    if best_bias is None:
        fail("no <EOS> bias splits these rows into ended and unended ones")
    decoder.projection.bias[EOS] += best_bias


def envdrop_speaker_case(case):
    shapes = case.shapes("envdrop", "envdrop_speaker_quick.json")
    vocab, embedding = shapes["decoder"]["embedding.weight"]
    hidden = shapes["decoder"]["attention_layer.linear_in.weight"][0]
    row = shapes["encoder"]["lstm.weight_ih_l0"][1]
    parts = {"encoder": EnvDropSpeakerEncoder(row, hidden),
             "decoder": EnvDropSpeakerDecoder(vocab, embedding, hidden)}
    bos = vocab - 1
    torch.manual_seed(23)
    batch = 8
    route = {"candidates": torch.rand(batch, 3, row) - 0.5,
             "views": torch.rand(batch, 3, 36, row) - 0.5, "lengths": torch.tensor([3] * batch)}
    randomize(parts["encoder"], 21)
    randomize(parts["decoder"], 22)
    with torch.no_grad():  # <UNK> the likeliest word (masked), <BOS> likely
        parts["decoder"].projection.bias[UNK] += 30
        parts["decoder"].projection.bias[bos] += 1.0
    optimizers = {k: train_two_iterations([m], 24) for k, m in parts.items()}
    for m in parts.values():
        m.eval()
    with torch.no_grad():
        ctx = parts["encoder"](route["candidates"], route["views"])
        make_some_rows_end(parts["decoder"], ctx, bos)
        reference = parts["decoder"].infer_batch(ctx, bos)
    path = envdrop_checkpoint(os.path.join(case.tmp, "best_val_unseen_bleu"), parts, optimizers)
    out = case.imported("envdrop", [path], "envdrop_speaker_quick.json", "envdrop_speaker")
    words = torch.randint(1, vocab, (batch, 4))
    with torch.no_grad():
        expected = parts["decoder"](words, ctx)[0]
    diff = compare_logits(case.tmp, out, "envdrop speaker", dict(words=words, **route), expected)
    got = probe(case.tmp, out, "envdrop_decode", dict(decode=True, **route))["tokens"]
    names = case.vocab + ["<BOS>"]
    want = [[names[i] for i in ids] for ids in reference]
    if got != want:
        fail("EnvDrop speaker's greedy instructions differ:\nvln %s\nreference %s" % (got, want))
    if not any(len(r) == 0 for r in want) or not any(len(r) > 0 for r in want):
        fail("the case needs rows with and without <EOS>: %s" % want)
    print("envdrop: speaker checkpoint imported; teacher-forced logits equal the reference "
          "(max diff %.2g); greedy with only <UNK> masked and shrink gives the reference's "
          "instructions (%d of %d empty)" % (diff, sum(len(r) == 0 for r in want), len(want)))
    del parts["decoder"].projection.bias
    broken = {"encoder": {"state_dict": parts["encoder"].state_dict()},
              "decoder": {"state_dict": parts["decoder"].state_dict()}}
    torch.save(broken, path)
    case.refused("envdrop", [path], "envdrop_speaker_quick.json", "nobias",
                 "decoder.projection.bias", "missing")


# ---- Digest 9's listing at the references' default sizes --------------------------------------

DIGEST = """
seq2seq encoder embedding.weight V,256 lstm.weight_ih_l0 2048,256 lstm.weight_hh_l0 2048,512
 lstm.bias_ih_l0 2048 lstm.bias_hh_l0 2048 encoder2decoder.weight 512,512 encoder2decoder.bias 512
seq2seq decoder embedding.weight 8,32 lstm.weight_ih 2048,2080 lstm.weight_hh 2048,512
 lstm.bias_ih 2048 lstm.bias_hh 2048 attention_layer.linear_in.weight 512,512
 attention_layer.linear_out.weight 512,1024 decoder2action.weight 6,512 decoder2action.bias 6
follower encoder embedding.weight V,300 lstm.weight_ih_l0 2048,300 lstm.weight_hh_l0 2048,512
 lstm.bias_ih_l0 2048 lstm.bias_hh_l0 2048 encoder2decoder.weight 512,512 encoder2decoder.bias 512
follower decoder lstm.weight_ih 2048,4352 lstm.weight_hh 2048,512 lstm.bias_ih 2048
 lstm.bias_hh 2048 visual_attention_layer.linear_in_h.weight 256,512
 visual_attention_layer.linear_in_h.bias 256 visual_attention_layer.linear_in_v.weight 256,2176
 visual_attention_layer.linear_in_v.bias 256 text_attention_layer.linear_in.weight 512,512
 text_attention_layer.linear_out.weight 512,1024 decoder2action.linear_in_h.weight 256,512
 decoder2action.linear_in_h.bias 256 decoder2action.linear_in_a.weight 256,2176
 decoder2action.linear_in_a.bias 256 decoder2action.linear_out.weight 1,256
 decoder2action.linear_out.bias 1
speaker encoder visual_attention_layer.linear_in_h.weight 256,512
 visual_attention_layer.linear_in_h.bias 256 visual_attention_layer.linear_in_v.weight 256,2176
 visual_attention_layer.linear_in_v.bias 256 lstm.weight_ih 2048,4352 lstm.weight_hh 2048,512
 lstm.bias_ih 2048 lstm.bias_hh 2048 encoder2decoder.weight 512,512 encoder2decoder.bias 512
speaker decoder embedding.weight V,300 lstm.weight_ih 2048,300 lstm.weight_hh 2048,512
 lstm.bias_ih 2048 lstm.bias_hh 2048 attention_layer.linear_in.weight 512,512
 attention_layer.linear_out.weight 512,1024 decoder2action.weight V,512 decoder2action.bias V
envdrop encoder embedding.weight V,256 lstm.weight_ih_l0 1024,256 lstm.weight_hh_l0 1024,256
 lstm.bias_ih_l0 1024 lstm.bias_hh_l0 1024 lstm.weight_ih_l0_reverse 1024,256
 lstm.weight_hh_l0_reverse 1024,256 lstm.bias_ih_l0_reverse 1024 lstm.bias_hh_l0_reverse 1024
 encoder2decoder.weight 512,512 encoder2decoder.bias 512
envdrop decoder embedding.0.weight 64,128 embedding.0.bias 64 lstm.weight_ih 2048,2240
 lstm.weight_hh 2048,512 lstm.bias_ih 2048 lstm.bias_hh 2048 feat_att_layer.linear_in.weight 2176,512
 attention_layer.linear_in.weight 512,512 attention_layer.linear_out.weight 512,1024
 candidate_att_layer.linear_in.weight 2176,512
envdrop critic state2value.0.weight 512,512 state2value.0.bias 512 state2value.3.weight 1,512
 state2value.3.bias 1
envdrop_speaker encoder lstm.weight_ih_l0 1024,2176 lstm.weight_hh_l0 1024,256 lstm.bias_ih_l0 1024
 lstm.bias_hh_l0 1024 lstm.weight_ih_l0_reverse 1024,2176 lstm.weight_hh_l0_reverse 1024,256
 lstm.bias_ih_l0_reverse 1024 lstm.bias_hh_l0_reverse 1024 attention_layer.linear_in.weight 2176,512
 attention_layer.linear_out.weight 512,2688 post_lstm.weight_ih_l0 1024,512
 post_lstm.weight_hh_l0 1024,256 post_lstm.bias_ih_l0 1024 post_lstm.bias_hh_l0 1024
 post_lstm.weight_ih_l0_reverse 1024,512 post_lstm.weight_hh_l0_reverse 1024,256
 post_lstm.bias_ih_l0_reverse 1024 post_lstm.bias_hh_l0_reverse 1024
envdrop_speaker decoder embedding.weight V,256 lstm.weight_ih_l0 2048,256 lstm.weight_hh_l0 2048,512
 lstm.bias_ih_l0 2048 lstm.bias_hh_l0 2048 attention_layer.linear_in.weight 512,512
 attention_layer.linear_out.weight 512,1024 projection.weight V,512 projection.bias V
"""
# The tensors digest 9 lists that the forward passes never read, which --print-shapes omits.
UNUSED = {"envdrop": ["decoder.feat_att_layer.linear_out.weight",
                      "decoder.candidate_att_layer.linear_out.weight"],
          "envdrop_speaker": ["decoder.baseline_projection.0.weight",
                              "decoder.baseline_projection.0.bias",
                              "decoder.baseline_projection.3.weight",
                              "decoder.baseline_projection.3.bias"]}


def digest_listing(vocab_rows):
    """{model: {part: {name: shape}}} from DIGEST, V = the vocabulary's rows per model."""
    out, model, part = {}, None, None
    tokens = DIGEST.split()
    i = 0
    while i < len(tokens):
        if tokens[i] in vocab_rows and tokens[i + 1] in ("encoder", "decoder", "critic"):
            model, part = tokens[i], tokens[i + 1]
            out.setdefault(model, {})[part] = {}
            i += 2
            continue
        shape = [vocab_rows[model] if d == "V" else int(d) for d in tokens[i + 1].split(",")]
        out[model][part][tokens[i]] = shape
        i += 2
    return out


def write_feature_tsv(data, path, dim):
    """The official TSV layout (digest 2.3) with zero features of `dim` for every viewpoint."""
    blob = base64.b64encode(np.zeros((36, dim), np.float32).tobytes()).decode()
    with open(path, "w") as out:
        for scan in open(os.path.join(data, "scans.txt")).read().split():
            with open(os.path.join(data, "connectivity", scan + "_connectivity.json")) as f:
                for record in json.load(f):
                    out.write("\t".join([scan, record["image_id"], "640", "480", "60", blob]) +
                              "\n")


def reference_sizes_case(case):
    """--print-shapes of each *_r2r_reference recipe (hidden 512, 2048 + 128 features, 991-line
    vocabulary) is digest 9's listing, the vocabulary rows by each code base's rule."""
    vocab991 = write_vocab(os.path.join(case.tmp, "vocab991.txt"), build_vocab(case.texts, 991))
    tsv = os.path.join(case.tmp, "resnet_zeros.tsv")
    write_feature_tsv(case.data, tsv, 2048)
    listing = digest_listing({"seq2seq": 991, "follower": 991, "speaker": 991, "envdrop": 992,
                              "envdrop_speaker": 992})
    recipes = {"seq2seq": ("seq2seq", "seq2seq_r2r_reference.json"),
               "follower": ("speaker_follower", "follower_r2r_reference.json"),
               "speaker": ("speaker_follower", "speaker_r2r_reference.json"),
               "envdrop": ("envdrop", "envdrop_r2r_reference.json"),
               "envdrop_speaker": ("envdrop", "envdrop_speaker_r2r_reference.json")}
    for model, (source, recipe) in recipes.items():
        args = ["--recipe", os.path.join(repo, "recipes", recipe), "--vocab", vocab991,
                "--set", "data.dir=" + json.dumps(case.data), "--set",
                "data.features=" + json.dumps(tsv)]
        got = json.loads(run([vln_import, "--from", source] + args + ["--print-shapes"]).stdout)
        want = {part: {k: v for k, v in names.items()
                       if part + "." + k not in UNUSED.get(model, [])}
                for part, names in listing[model].items()}
        if got != want:
            fail("%s: --print-shapes differs from digest 9:\nvln %s\ndigest %s" %
                 (model, json.dumps(got, sort_keys=True), json.dumps(want, sort_keys=True)))
    print("reference sizes: the five models' tensor names and shapes equal digest 9's listing")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "world")
        run([vln_world, "build", "--preset", "tiny", "--seed", "1", "--out", data,
             "--no-progress"])
        with open(os.path.join(data, "R2R_train.json")) as f:
            train = [text for p in json.load(f) for text in p["instructions"]]
        case = Case(tmp, data, build_vocab(train, VOCAB_LINES))
        seq2seq_case(case)
        follower_case(case)
        envdrop_case(case)
        sf_speaker_case(case)
        envdrop_speaker_case(case)
        reference_sizes_case(case)


main()
