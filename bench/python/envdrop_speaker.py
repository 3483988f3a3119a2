"""EnvDrop speaker (Tan, Yu, Bansal 2019) training step, PyTorch eager, in the reference's plain
style: the route read by walking a Python panoramic environment along each episode's path
(view rows and the taken candidate's row built per step in Python), nn.LSTM bidirectional
encoders (packed), attention modules, an nn.LSTM decoder under teacher forcing. It is NOT the
reference code: the network and the step are our C++ agent's (src/models/envdrop_speaker.cpp,
src/agents/envdrop/envdrop_speaker_agent.cpp) with the causal module off:

  encoder: the route's candidate rows (the move taken at each step, a zero row for the final
           STOP step), feature dropout on the visual columns -> LSTM(R, H/2, bidirectional)
           packed -> dropout; per step attention with that state as query over the step's 36
           view rows (feature-dropped too), h~ = tanh(W_out[weighted ; h]) -> dropout ->
           LSTM(H, H/2, bidirectional) packed -> dropout = the context.
  decoder: Embedding(vocab, W, padding_idx 0) -> dropout -> LSTM(W, H) from a zero state ->
           dropout -> attention over the context (masked past the route's end; no biases,
           h~ = tanh(W_out[weighted ; h])) -> dropout -> Linear(H, vocab).
  step:    inputs <BOS> + targets[:-1], targets = words + <EOS> (cut to max_length, the last
           forced to <EOS>), cross-entropy averaged over the non-PAD targets; one optimiser
           (train.optimizer, adam) over all parameters; train.grad_clip (0 in the recipes: no
           clipping) over all parameters together.
The encoder follows bench.style (step_env.bench_option "encoder"): "packed" (bench.style
reference: the reference's bidirectional nn.LSTM over pack_padded_sequence) or "cell" (bench.style
matched, the default: one fused nn.LSTM per direction, the backward one over each route reversed
within its length, as our C++ encoder; same results and parameter count).
"""

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

import step_env as se
from envdrop import pad_batch


def speaker_targets(vocab, text):
    """EnvDropSpeakerAgent::targets: words + <EOS>, cut to max_length with the last forced to
    <EOS> (step_env.Vocab.encode_speaker cuts without forcing it: this is the local helper)."""
    ids = vocab.encode(text) + [vocab.EOS]
    if len(ids) > vocab.max_length:
        ids = ids[:max(vocab.max_length, 1)]
        ids[-1] = vocab.EOS
    return ids


class Bidirectional(nn.Module):
    """A bidirectional LSTM over x [B, T, D] whose directions stop at each route's length:
    outputs [B, T, H] ([forward ; backward], zeros past a route's end).
    mode "packed" (default): the reference's bidirectional nn.LSTM over pack_padded_sequence
    (its CPU backward in torch 1.13 is slow: per-step narrow() gradients of the whole packed
    input). mode "reversed": one fused nn.LSTM per direction over the padded batch, the backward
    one reading each route reversed within its length, outputs zeroed past the end (what our C++
    encoder does; identical results and parameter count)."""

    def __init__(self, input_size, hidden_size, mode):
        super().__init__()
        self.mode = mode
        if mode == "packed":
            self.lstm = nn.LSTM(input_size, hidden_size, 1, batch_first=True, bidirectional=True)
        else:
            self.lstm_forward = nn.LSTM(input_size, hidden_size, 1, batch_first=True)
            self.lstm_backward = nn.LSTM(input_size, hidden_size, 1, batch_first=True)

    def forward(self, x, lengths):
        if self.mode == "packed":
            packed = pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
            out, _ = self.lstm(packed)
            ctx, _ = pad_packed_sequence(out, batch_first=True, total_length=x.size(1))
            return ctx
        t = torch.arange(x.size(1)).unsqueeze(0)  # 1 x T
        length = lengths.unsqueeze(1)  # B x 1
        index = torch.where(t < length, length - 1 - t, t)
        fwd, _ = self.lstm_forward(x)
        reversed_x = x.gather(1, index.unsqueeze(2).expand_as(x))
        bwd, _ = self.lstm_backward(reversed_x)
        bwd = bwd.gather(1, index.unsqueeze(2).expand_as(bwd))
        valid = (t < length).unsqueeze(2).to(x.dtype)
        return torch.cat((fwd, bwd), 2) * valid


class SoftDotAttention(nn.Module):
    """score = context . (W_in q) (no biases), masked softmax, h~ = tanh(W_out[weighted ; q])."""

    def __init__(self, query_dim, ctx_dim):
        super().__init__()
        self.linear_in = nn.Linear(query_dim, ctx_dim, bias=False)
        self.linear_out = nn.Linear(query_dim + ctx_dim, query_dim, bias=False)

    def forward(self, h, context, mask=None):
        """h [N, Q], context [N, V, R] -> (h~ [N, Q], weighted [N, R])."""
        target = self.linear_in(h).unsqueeze(2)  # N x R x 1
        attn = torch.bmm(context, target).squeeze(2)  # N x V
        if mask is not None:
            attn = attn.masked_fill(mask, -float("inf"))
        attn = F.softmax(attn, dim=1)
        weighted = torch.bmm(attn.unsqueeze(1), context).squeeze(1)  # N x R
        return torch.tanh(self.linear_out(torch.cat((weighted, h), 1))), weighted

    def forward_sequence(self, queries, context, mask):
        """Every query of a sequence at once: queries [B, L, Q], context [B, T, R], mask [B, T]
        -> h~ [B, L, Q] (batched products, as our C++ forward_sequence)."""
        target = self.linear_in(queries)  # B x L x R
        attn = torch.bmm(target, context.transpose(1, 2))  # B x L x T
        attn = attn.masked_fill(mask.unsqueeze(1), -float("inf"))
        weighted = torch.bmm(F.softmax(attn, dim=2), context)  # B x L x R
        return torch.tanh(self.linear_out(torch.cat((weighted, queries), 2)))


class SpeakerEncoder(nn.Module):
    def __init__(self, feature_dim, angle_dim, hidden_size, dropout_ratio, feature_dropout,
                 mode="packed"):
        super().__init__()
        if mode not in ("packed", "reversed"):
            raise se.InputError("bench.encoder: expected \"packed\" or \"reversed\", got %r"
                                % mode)
        self.mode = mode
        row = feature_dim + angle_dim
        self.feature_dim = feature_dim
        self.hidden_size = hidden_size
        self.lstm = Bidirectional(row, hidden_size // 2, mode)
        self.drop = nn.Dropout(dropout_ratio)
        self.drop3 = nn.Dropout(feature_dropout)
        self.attention_layer = SoftDotAttention(hidden_size, row)
        self.post_lstm = Bidirectional(hidden_size, hidden_size // 2, mode)

    def forward(self, action_embeds, feature, lengths):
        """action_embeds [B, T, R] (the taken candidates' rows), feature [B, T, 36, R]."""
        d = self.feature_dim
        x = action_embeds
        if d > 0:  # feature dropout on the visual columns (fresh per-batch tensors)
            x[..., :d] = self.drop3(x[..., :d])
        ctx = self.drop(self.lstm(x, lengths))
        batch_size, max_length, _ = ctx.size()
        if d > 0:
            feature[..., :d] = self.drop3(feature[..., :d])
        x, _ = self.attention_layer(ctx.contiguous().view(-1, self.hidden_size),
                                    feature.view(batch_size * max_length, -1, feature.size(3)))
        x = self.drop(x.view(batch_size, max_length, -1))
        return self.drop(self.post_lstm(x, lengths))


class SpeakerDecoder(nn.Module):
    def __init__(self, vocab_size, embedding_size, hidden_size, dropout_ratio):
        super().__init__()
        self.hidden_size = hidden_size
        self.embedding = nn.Embedding(vocab_size, embedding_size, padding_idx=0)
        self.lstm = nn.LSTM(embedding_size, hidden_size, batch_first=True)
        self.drop = nn.Dropout(dropout_ratio)
        self.attention_layer = SoftDotAttention(hidden_size, hidden_size)
        self.projection = nn.Linear(hidden_size, vocab_size)

    def forward(self, words, ctx, ctx_mask, h0, c0):
        embeds = self.drop(self.embedding(words))
        x, (h1, c1) = self.lstm(embeds, (h0, c0))
        x = self.attention_layer.forward_sequence(self.drop(x), ctx, ctx_mask)
        logit = self.projection(self.drop(x))
        return logit, h1, c1


class EnvDropSpeaker:
    def __init__(self, recipe, world, vocab, args):
        get = lambda k: se.recipe_get(recipe, k)
        se.refuse_unsupported(recipe, "envdrop_speaker.py")
        self.world = world
        self.vocab = vocab
        self.batch_size = int(get("train.batch_size"))
        self.hidden = int(get("model.hidden"))
        dropout = float(get("model.dropout"))
        torch.manual_seed(int(args.seed))
        self.encoder = SpeakerEncoder(world.feature_dim, se.ANGLE_FEATURE_SIZE, self.hidden,
                                      dropout, float(get("model.feature_dropout")),
                                      # bench.style matched: our C++ form, each direction over the route reversed within its length
                                      {"cell": "reversed"}.get(se.bench_option(recipe, "encoder"),
                                                               se.bench_option(recipe, "encoder")))
        self.decoder = SpeakerDecoder(vocab.size, int(get("model.word_embedding")), self.hidden,
                                      dropout)
        self.env = se.PanoramicEnv(world, self.batch_size)
        self.options = {"encoder": self.encoder.mode}
        self.optimizer = se.make_optimizer(recipe, self.parameters())
        self.loop = se.TrainLoop(recipe, world, self.teacher_forcing, [self.optimizer],
                                 [self.parameters()], seed=int(args.seed))

    def parameters(self):
        return list(self.encoder.parameters()) + list(self.decoder.parameters())

    def from_path(self, episodes):
        """Walks the environment along each episode's path: per step the 36 view rows and the
        row of the candidate moving to the next viewpoint (zeros for the final STOP step)."""
        obs = self.env.reset(episodes)
        batch = len(episodes)
        lengths = [max(1, len(ep["path"])) for ep in episodes]
        steps = max(lengths)
        row = self.world.feature_dim + se.ANGLE_FEATURE_SIZE
        can_feats = torch.zeros(batch, steps, row)
        img_feats = torch.zeros(batch, steps, se.VIEW_COUNT, row)
        for t in range(steps):
            chosen = [-1] * batch
            for i, ep in enumerate(episodes):
                if self.env.ended[i] or t >= len(ep["path"]):
                    continue
                ob = obs[i]
                img_feats[i, t] = self.env.view_features(ob)
                if t + 1 >= len(ep["path"]):
                    chosen[i] = len(ob["candidates"])  # STOP keeps its zero row
                    continue
                nxt = ep["path"][t + 1]
                for k, c in enumerate(ob["candidates"]):
                    if c["viewpointId"] == nxt:
                        can_feats[i, t] = c["feature"]
                        chosen[i] = k
                        break
                else:
                    raise se.InputError("%s: path[%d] %s is not a navigable candidate from %s"
                                        % (ep["instr_id"], t + 1, nxt, ob["viewpoint"]))
            obs = self.env.step(chosen, obs)
        return can_feats, img_feats, torch.tensor(lengths, dtype=torch.long)

    def teacher_forcing(self, episodes):
        self.encoder.train()
        self.decoder.train()
        can_feats, img_feats, lengths = self.from_path(episodes)
        ctx = self.encoder(can_feats, img_feats, lengths)
        ctx_mask = torch.arange(ctx.size(1)).unsqueeze(0) >= lengths.unsqueeze(1)
        targets, _ = pad_batch([speaker_targets(self.vocab, ep["instruction"])
                                for ep in episodes])
        words = torch.cat((torch.full((targets.size(0), 1), self.vocab.bos, dtype=torch.long),
                           targets[:, :-1]), 1)
        h0 = torch.zeros(1, len(episodes), self.hidden)
        c0 = torch.zeros(1, len(episodes), self.hidden)
        logits, _, _ = self.decoder(words, ctx, ctx_mask, h0, c0)
        return F.cross_entropy(logits.reshape(-1, logits.size(2)), targets.reshape(-1),
                               ignore_index=self.vocab.PAD)

    def step(self):
        return self.loop.step()


def build(recipe, world, vocab, args):
    return EnvDropSpeaker(recipe, world, vocab, args)
