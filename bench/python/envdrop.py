"""EnvDrop listener (Tan, Yu, Bansal 2019) training step, PyTorch eager, in the reference's plain
style: an nn.LSTM bidirectional encoder over the packed instruction, an nn.LSTMCell decoder
stepped in a Python loop over a Python panoramic environment, the candidates and view rows built
per step in Python, attention modules, an A2C critic. It is NOT the reference code: the network
and the step are our C++ agent's (src/models/envdrop.cpp, src/agents/envdrop/envdrop_agent.cpp,
a2c.cpp) with the causal module and back-translation off:

  encoder: Embedding(vocab, W, padding_idx 0) -> dropout -> LSTM(W, H/2, bidirectional) packed;
           h~_0 = tanh(Linear(H, H)(max over time of the context)) (subout max; padded zeros
           take part) or tanh(Linear([h_bwd ; h_fwd])) (subout tanh); c_0 = [c_bwd ; c_fwd];
           context dropout.
  decoder: a~ = dropout(tanh(Linear(128, A)(angle feature of the agent's heading, elevation)));
           feature dropout on the visual columns of the view rows and of the candidate rows
           (independent masks); f~ = attention(query dropout(h~_{t-1})) over the 36 view rows
           (weighted sum only); h, c = LSTMCell([a~ ; f~], (h~_{t-1}, c_{t-1}));
           h~ = tanh(W_out [attn_instr(dropout(h)) ; dropout(h)]);
           logit_k = g_k . (W_G dropout(h~)), -inf on padding.
  critic:  Linear(H, H) -> ReLU -> dropout -> Linear(H, 1) on h.
  step (train.feedback sample): two batches of train.batch_size; a teacher-forced rollout on the
           first (train.ml_weight x CE summed over batch and steps / B), a sampled rollout on the
           second with the A2C loss (reward +-2 for STOP within / beyond 3 m, else the sign of the
           distance change, 0 for no change; gamma 0.9; critic bootstrap of unfinished episodes,
           no grad; policy + 0.5 value - 0.01 entropy, / the total mask); one backward; the
           encoder's and the decoder's gradients clipped separately to train.grad_clip; one
           optimiser (train.optimizer, rmsprop) per network. train.feedback teacher: the first
           rollout only, weight 1.
The encoder follows bench.style (step_env.bench_option "encoder"): "packed" (bench.style
reference: the reference's nn.LSTM over pack_padded_sequence) or "cell" (bench.style matched, the
default: an nn.LSTMCell per direction stepped over the padded batch, our C++ encoder's
computation; same results and parameter count).
"""

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

import step_env as se

GAMMA = 0.9  # a2c.hpp kGamma
SUCCESS_DISTANCE = 3.0  # kSuccessDistance
STOP_REWARD = 2.0  # kStopReward
VALUE_COEFFICIENT = 0.5  # kValueCoefficient
ENTROPY_COEFFICIENT = 0.01  # kEntropyCoefficient
IGNORE_ID = -1  # CE ignore_index for agents that ended (envdrop_agent.cpp kIgnoreTarget)


def encode_instruction(vocab, text):
    """EnvDropAgent::encode: <BOS> words <EOS>, at most max_length ids with the last forced to
    <EOS> when cut. (step_env.Vocab has no EnvDrop encoding: this is the local helper.)"""
    ids = [vocab.bos] + vocab.encode(text) + [vocab.EOS]
    cap = max(vocab.max_length, 2)
    if len(ids) > cap:
        ids = ids[:cap]
        ids[-1] = vocab.EOS
    return ids


def pad_batch(sequences):
    """models::pad_tokens: (LongTensor [B, Lmax] padded with 0, LongTensor [B] lengths)."""
    longest = max(len(s) for s in sequences)
    tokens = torch.zeros(len(sequences), longest, dtype=torch.long)
    for i, s in enumerate(sequences):
        tokens[i, :len(s)] = torch.tensor(s, dtype=torch.long)
    return tokens, torch.tensor([len(s) for s in sequences], dtype=torch.long)


class EncoderLSTM(nn.Module):
    """mode "packed" (default): the reference's bidirectional nn.LSTM over
    pack_padded_sequence (its CPU backward in torch 1.13 is slow: per-step narrow() gradients of
    the whole packed input). mode "cell": one nn.LSTMCell per direction stepped over the padded
    batch, each row's state frozen outside its tokens, the backward direction starting at each
    row's last token (our C++ encoder's computation, which also hoists the input projection
    out of the loop; identical results and parameter count)."""

    def __init__(self, vocab_size, embedding_size, hidden_size, dropout_ratio, subout,
                 mode="packed"):
        super().__init__()
        if mode not in ("packed", "cell"):
            raise se.InputError("bench.encoder: expected \"packed\" or \"cell\", got %r" % mode)
        self.mode = mode
        self.direction_hidden = hidden_size // 2
        self.embedding = nn.Embedding(vocab_size, embedding_size, padding_idx=0)
        self.drop = nn.Dropout(dropout_ratio)
        if mode == "packed":
            self.lstm = nn.LSTM(embedding_size, hidden_size // 2, 1, batch_first=True,
                                bidirectional=True)
        else:
            self.lstm_forward = nn.LSTMCell(embedding_size, hidden_size // 2)
            self.lstm_backward = nn.LSTMCell(embedding_size, hidden_size // 2)
        self.encoder2decoder = nn.Linear(hidden_size, hidden_size)
        self.subout = subout

    def _direction(self, cell, embeds, lengths, backward):
        batch, steps = embeds.size(0), embeds.size(1)
        h = embeds.new_zeros(batch, self.direction_hidden)
        c = embeds.new_zeros(batch, self.direction_hidden)
        inputs = embeds.unbind(1)
        outputs = [None] * steps
        for k in range(steps):
            t = steps - 1 - k if backward else k
            h_next, c_next = cell(inputs[t], (h, c))
            active = (lengths > t).unsqueeze(1)
            h = torch.where(active, h_next, h)
            c = torch.where(active, c_next, c)
            outputs[t] = h_next * active.to(h_next.dtype)
        return torch.stack(outputs, 1), h, c

    def forward(self, tokens, lengths):
        embeds = self.drop(self.embedding(tokens))
        if self.mode == "packed":
            packed = pack_padded_sequence(embeds, lengths, batch_first=True,
                                          enforce_sorted=False)
            enc_h, (enc_h_t, enc_c_t) = self.lstm(packed)
            ctx, _ = pad_packed_sequence(enc_h, batch_first=True, total_length=tokens.size(1))
            # enc_h_t / enc_c_t: [2, B, H/2], [0] = forward, [1] = backward.
            h_fwd, h_bwd, c_fwd, c_bwd = enc_h_t[0], enc_h_t[1], enc_c_t[0], enc_c_t[1]
        else:
            out_fwd, h_fwd, c_fwd = self._direction(self.lstm_forward, embeds, lengths, False)
            out_bwd, h_bwd, c_bwd = self._direction(self.lstm_backward, embeds, lengths, True)
            ctx = torch.cat((out_fwd, out_bwd), 2)
        if self.subout == "max":  # padded positions (zeros) take part in the max
            h_t = torch.tanh(self.encoder2decoder(ctx.max(1)[0]))
        else:
            h_t = torch.tanh(self.encoder2decoder(torch.cat((h_bwd, h_fwd), 1)))
        c_t = torch.cat((c_bwd, c_fwd), 1)
        return self.drop(ctx), h_t, c_t


class SoftDotAttention(nn.Module):
    """score = context . (W_in h) (no biases); with `output_tilde` h~ = tanh(W_out[weighted ; h])
    (the instruction attention), without it the weighted rows and the raw scores (the view
    attention and the candidate scoring: our C++ RowAttention, which has no W_out)."""

    def __init__(self, query_dim, ctx_dim, output_tilde=True):
        super().__init__()
        self.linear_in = nn.Linear(query_dim, ctx_dim, bias=False)
        self.output_tilde = output_tilde
        if output_tilde:
            self.linear_out = nn.Linear(query_dim + ctx_dim, query_dim, bias=False)

    def forward(self, h, context, mask=None):
        target = self.linear_in(h).unsqueeze(2)  # B x R x 1
        logit = torch.bmm(context, target).squeeze(2)  # B x N
        if mask is not None:
            logit = logit.masked_fill(mask, -float("inf"))
        attn = F.softmax(logit, dim=1)
        weighted = torch.bmm(attn.unsqueeze(1), context).squeeze(1)  # B x R
        if not self.output_tilde:
            return weighted, logit
        return torch.tanh(self.linear_out(torch.cat((weighted, h), 1))), attn


class AttnDecoderLSTM(nn.Module):
    def __init__(self, embedding_size, hidden_size, dropout_ratio, feature_dim, angle_dim,
                 feature_dropout):
        super().__init__()
        row = feature_dim + angle_dim
        self.feature_dim = feature_dim
        self.embedding = nn.Sequential(nn.Linear(angle_dim, embedding_size), nn.Tanh())
        self.drop = nn.Dropout(dropout_ratio)
        self.drop_env = nn.Dropout(feature_dropout)
        self.feat_att_layer = SoftDotAttention(hidden_size, row, output_tilde=False)
        self.lstm = nn.LSTMCell(embedding_size + row, hidden_size)
        self.attention_layer = SoftDotAttention(hidden_size, hidden_size)
        self.candidate_att_layer = SoftDotAttention(hidden_size, row, output_tilde=False)

    def forward(self, action, feature, cand_feat, prev_h1, c_0, ctx, ctx_mask, cand_mask):
        action_embeds = self.drop(self.embedding(action))
        d = self.feature_dim
        if d > 0:  # feature dropout on the visual columns only (fresh per-step tensors)
            feature[..., :d] = self.drop_env(feature[..., :d])
        attn_feat, _ = self.feat_att_layer(self.drop(prev_h1), feature)
        h_1, c_1 = self.lstm(torch.cat((action_embeds, attn_feat), 1), (prev_h1, c_0))
        h_1_drop = self.drop(h_1)
        h_tilde, _ = self.attention_layer(h_1_drop, ctx, ctx_mask)
        if d > 0:
            cand_feat[..., :d] = self.drop_env(cand_feat[..., :d])
        _, logit = self.candidate_att_layer(self.drop(h_tilde), cand_feat)
        logit = logit.masked_fill(cand_mask, -float("inf"))
        return h_1, c_1, logit, h_tilde


class Critic(nn.Module):
    def __init__(self, hidden_size, dropout_ratio):
        super().__init__()
        self.state2value = nn.Sequential(
            nn.Linear(hidden_size, hidden_size), nn.ReLU(), nn.Dropout(dropout_ratio),
            nn.Linear(hidden_size, 1))

    def forward(self, state):
        return self.state2value(state).squeeze(1)


class EnvDropAgent:
    def __init__(self, recipe, world, vocab, args):
        get = lambda k: se.recipe_get(recipe, k)
        se.refuse_unsupported(recipe, "envdrop.py")
        self.feedback = get("train.feedback")
        if self.feedback not in ("teacher", "sample"):
            raise se.InputError("bench/python/envdrop.py: train.feedback %r: the listener trains "
                                "with teacher or sample" % self.feedback)
        self.world = world
        self.vocab = vocab
        self.ml_weight = float(get("train.ml_weight"))
        self.max_episode_len = int(get("train.max_episode_len"))
        self.batch_size = int(get("train.batch_size"))
        hidden = int(get("model.hidden"))
        dropout = float(get("model.dropout"))
        torch.manual_seed(int(args.seed))
        self.encoder = EncoderLSTM(vocab.size, int(get("model.word_embedding")), hidden, dropout,
                                   get("model.subout"),
                                   se.bench_option(recipe, "encoder"))
        self.decoder = AttnDecoderLSTM(int(get("model.action_embedding")), hidden, dropout,
                                       world.feature_dim, se.ANGLE_FEATURE_SIZE,
                                       float(get("model.feature_dropout")))
        self.critic = Critic(hidden, dropout)
        self.env = se.PanoramicEnv(world, self.batch_size)
        self.optimizers = [se.make_optimizer(recipe, m.parameters())
                           for m in (self.encoder, self.decoder, self.critic)]
        clip_groups = [list(self.encoder.parameters()), list(self.decoder.parameters())]
        self.loop = se.TrainLoop(recipe, world, self.train_loss, self.optimizers, clip_groups,
                                 seed=int(args.seed))
        self.last_terms = {}
        self.options = {"encoder": self.encoder.mode, "feedback": self.feedback}

    def parameters(self):
        return (list(self.encoder.parameters()) + list(self.decoder.parameters())
                + list(self.critic.parameters()))

    # ---- per-step inputs, built in Python from the observations ----

    def get_input_feat(self, obs):
        input_a_t = np.zeros((len(obs), se.ANGLE_FEATURE_SIZE), np.float32)
        for i, ob in enumerate(obs):
            input_a_t[i] = se.angle_feature(ob["heading"], ob["elevation"])
        f_t = torch.stack([self.env.view_features(ob) for ob in obs])
        lengths = [len(ob["candidates"]) + 1 for ob in obs]  # + STOP
        cand_feat = torch.zeros(len(obs), max(lengths), f_t.size(2))
        for i, ob in enumerate(obs):
            for j, c in enumerate(ob["candidates"]):
                cand_feat[i, j, :] = c["feature"]
        cand_mask = torch.arange(max(lengths)).unsqueeze(0) >= torch.tensor(lengths).unsqueeze(1)
        return torch.from_numpy(input_a_t), f_t, cand_feat, cand_mask

    # ---- rollouts ----

    def encode(self, episodes):
        tokens, lengths = pad_batch([encode_instruction(self.vocab, ep["instruction"])
                                     for ep in episodes])
        ctx, h_t, c_t = self.encoder(tokens, lengths)
        ctx_mask = torch.arange(tokens.size(1)).unsqueeze(0) >= lengths.unsqueeze(1)
        return ctx, ctx_mask, h_t, c_t

    def rollout(self, episodes, feedback):
        """The teacher-forced rollout's summed CE, or the sampled rollout's A2C loss."""
        batch = len(episodes)
        ctx, ctx_mask, h1, c_t = self.encode(episodes)  # the encoder's h0 serves as h~_0
        obs = self.env.reset(episodes)
        ml_loss = 0.0
        log_probs, entropies, values, rewards, masks = [], [], [], [], []
        for t in range(self.max_episode_len):
            teacher = [ob["teacher"] for ob in obs]
            if all(a == -1 for a in teacher):
                break
            se.count_decoder_step()
            input_a_t, f_t, cand_feat, cand_mask = self.get_input_feat(obs)
            h_t, c_t, logit, h1 = self.decoder(input_a_t, f_t, cand_feat, h1, c_t, ctx, ctx_mask,
                                               cand_mask)
            if feedback == "teacher":
                target = torch.tensor(teacher, dtype=torch.long)  # -1 = ended, ignored
                ml_loss = ml_loss + F.cross_entropy(logit, target, ignore_index=IGNORE_ID,
                                                    reduction="sum")
                chosen = teacher
            else:
                picked = torch.multinomial(F.softmax(logit.detach(), 1), 1).squeeze(1).tolist()
                chosen = [-1 if teacher[i] == -1 else picked[i] for i in range(batch)]
            before = obs
            obs = self.env.step(chosen, before)
            if feedback != "teacher":
                log_prob = F.log_softmax(logit, 1)
                safe = log_prob.masked_fill(cand_mask, 0.0)  # 0 * -inf would be NaN
                entropies.append(-(F.softmax(logit, 1) * safe).sum(1))
                index = torch.tensor([max(a, 0) for a in chosen], dtype=torch.long)
                log_probs.append(safe.gather(1, index.unsqueeze(1)).squeeze(1))
                values.append(self.critic(h_t))
                reward = np.zeros(batch, np.float32)
                mask = np.ones(batch, np.float32)
                for i in range(batch):
                    if teacher[i] == -1:  # ended before this step
                        reward[i] = 0.0
                        mask[i] = 0.0
                    elif chosen[i] == len(before[i]["candidates"]):  # STOP
                        reward[i] = (STOP_REWARD if obs[i]["distance"] < SUCCESS_DISTANCE
                                     else -STOP_REWARD)
                    else:
                        progress = before[i]["distance"] - obs[i]["distance"]
                        reward[i] = 1.0 if progress > 0 else -1.0 if progress < 0 else 0.0
                rewards.append(reward)
                masks.append(mask)
        if feedback == "teacher":
            return ml_loss
        return self.a2c_loss(obs, h1, c_t, ctx, ctx_mask, log_probs, entropies, values, rewards,
                             masks)

    def a2c_loss(self, obs, h1, c_t, ctx, ctx_mask, log_probs, entropies, values, rewards, masks):
        batch = len(obs)
        discount_reward = np.zeros(batch, np.float32)
        if not all(self.env.ended):  # V(h_T) of the unfinished episodes, detached
            with torch.no_grad():
                input_a_t, f_t, cand_feat, cand_mask = self.get_input_feat(obs)
                last_h, _, _, _ = self.decoder(input_a_t, f_t, cand_feat, h1, c_t, ctx, ctx_mask,
                                               cand_mask)
                last_value = self.critic(last_h)
            for i in range(batch):
                if not self.env.ended[i]:
                    discount_reward[i] = float(last_value[i])
        policy = value = entropy = 0.0
        total = 0.0
        for t in range(len(rewards) - 1, -1, -1):
            discount_reward = discount_reward * GAMMA + rewards[t]
            mask_ = torch.from_numpy(masks[t])
            r_ = torch.from_numpy(discount_reward.copy())
            v_ = values[t]
            a_ = (r_ - v_).detach()
            policy = policy + (-log_probs[t] * a_ * mask_).sum()
            value = value + (((r_ - v_) ** 2) * mask_).sum()
            entropy = entropy + (entropies[t] * mask_).sum()
            total = total + float(np.sum(masks[t]))
        return (policy + VALUE_COEFFICIENT * value - ENTROPY_COEFFICIENT * entropy) / max(total,
                                                                                         1.0)

    def train_loss(self, episodes):
        self.encoder.train()
        self.decoder.train()
        self.critic.train()
        reinforce = self.feedback == "sample"
        half = (len(episodes) + 1) // 2 if reinforce else len(episodes)
        il_batch, rl_batch = episodes[:half], episodes[half:] or episodes[:half]
        il = self.rollout(il_batch, "teacher")
        weight = self.ml_weight if reinforce else 1.0
        loss = il * (weight / len(il_batch))
        self.last_terms = {"il": float(loss)}
        if reinforce:
            rl = self.rollout(rl_batch, "sample")
            self.last_terms["rl"] = float(rl)
            loss = loss + rl
        return loss

    def step(self):
        per_step = 2 if self.feedback == "sample" else 1
        loss = self.loop.step(self.batch_size * per_step)
        se.log("  terms %s" % " ".join("%s %.4f" % kv for kv in self.last_terms.items()))
        return loss


def build(recipe, world, vocab, args):
    return EnvDropAgent(recipe, world, vocab, args)
