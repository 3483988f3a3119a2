"""Speaker-Follower's follower (Fried et al. 2018) training step, PyTorch eager, in the
reference's plain style (follower.py / model.py: nn.LSTM encoder over the packed reversed
instruction, an LSTMCell decoder stepped in Python over a Python panoramic environment that
re-sweeps the 36 views for every observation). The network and the step are our C++ agent's
(src/models/speaker_follower.cpp, src/agents/speaker_follower/follower_agent.cpp), module off:

  encoder: Seq2Seq's EncoderLSTM (learned embedding with dropout, context dropout,
           h0 = tanh(Linear(h_last)), c0 = c_last)
  decoder: f~_t = VisualSoftDotAttention(h_{t-1}, 36 panorama rows [D + 128]) (both sides
           projected to 256 with biases, weighted sum of the raw rows); LSTMCell(dropout(
           [u_{t-1} ; f~_t])); dropout(h_t) -> SoftDotAttention over the instruction -> h~_t;
           EltwiseProdScoring(h~_t, candidate rows) (dot 256) -> logits, -inf on padding
  step:    CE (ignore -1) summed over <= max_episode_len steps; u_0 = 0; u_t = the chosen
           candidate's row (the zero STOP row for ended agents); teacher/sample/argmax
           feedback; one Adam over all parameters.
"""

import torch
import torch.nn as nn
import torch.nn.functional as F

import step_env as se
from seq2seq import EncoderLSTM, SoftDotAttention

ATTENTION_DIM = 256  # FollowerAgent::kAttentionDim (SF 256)


class VisualSoftDotAttention(nn.Module):
    """SF's visual attention. rewritten=False: every row projected to dot_dim (the
    reference's arithmetic); rewritten=True: (W_v r + b_v) . q computed as r . (W_v^T q) +
    b_v . q (our C++'s arithmetic; the same values)."""

    def __init__(self, h_dim, v_dim, dot_dim=256, rewritten=True):
        super().__init__()
        self.rewritten = rewritten
        self.linear_in_h = nn.Linear(h_dim, dot_dim, bias=True)
        self.linear_in_v = nn.Linear(v_dim, dot_dim, bias=True)

    def forward(self, h, visual_context, mask=None):
        target = self.linear_in_h(h)  # B x dot
        if self.rewritten:
            row_query = torch.mm(target, self.linear_in_v.weight)  # B x v_dim
            offset = torch.mv(target, self.linear_in_v.bias)  # B
            attn = torch.bmm(visual_context, row_query.unsqueeze(2)).squeeze(2)
            attn = attn + offset.unsqueeze(1)
        else:
            context = self.linear_in_v(visual_context)  # B x N x dot
            attn = torch.bmm(context, target.unsqueeze(2)).squeeze(2)  # B x N
        if mask is not None:
            attn = attn.masked_fill(mask, -float("inf"))
        attn = F.softmax(attn, dim=1)
        weighted = torch.bmm(attn.unsqueeze(1), visual_context).squeeze(1)  # B x v_dim
        return weighted, attn


class EltwiseProdScoring(nn.Module):
    """SF's candidate scoring w . ((W_h h + b_h) * (W_a u + b_a)) + b. rewritten=True
    computes it as u . (W_a^T z) + b_a . z + b with z = w * (W_h h + b_h) (our C++)."""

    def __init__(self, h_dim, a_dim, dot_dim=256, rewritten=True):
        super().__init__()
        self.rewritten = rewritten
        self.linear_in_h = nn.Linear(h_dim, dot_dim, bias=True)
        self.linear_in_a = nn.Linear(a_dim, dot_dim, bias=True)
        self.linear_out = nn.Linear(dot_dim, 1, bias=True)

    def forward(self, h, all_u_t, mask=None):
        if self.rewritten:
            z = self.linear_in_h(h) * self.linear_out.weight  # B x dot
            action_query = torch.mm(z, self.linear_in_a.weight)  # B x a_dim
            offset = torch.mv(z, self.linear_in_a.bias) + self.linear_out.bias  # B
            return torch.bmm(all_u_t, action_query.unsqueeze(2)).squeeze(2) + offset.unsqueeze(1)
        target = self.linear_in_h(h).unsqueeze(1)  # B x 1 x dot
        context = self.linear_in_a(all_u_t)  # B x K x dot
        return self.linear_out(target * context).squeeze(2)  # B x K


class AttnDecoderLSTM(nn.Module):
    def __init__(self, action_embedding_size, hidden_size, dropout_ratio, feature_size,
                 rewritten=True):
        super().__init__()
        self.drop = nn.Dropout(dropout_ratio)
        self.lstm = nn.LSTMCell(action_embedding_size + feature_size, hidden_size)
        self.visual_attention_layer = VisualSoftDotAttention(hidden_size, feature_size,
                                                             ATTENTION_DIM, rewritten)
        self.attention_layer = SoftDotAttention(hidden_size)
        self.decoder2action = EltwiseProdScoring(hidden_size, action_embedding_size,
                                                 ATTENTION_DIM, rewritten)

    def forward(self, u_t_prev, all_u_t, visual_context, h_0, c_0, ctx, ctx_mask):
        feature, alpha_v = self.visual_attention_layer(h_0, visual_context)
        concat_input = torch.cat((u_t_prev, feature), 1)
        drop = self.drop(concat_input)
        h_1, c_1 = self.lstm(drop, (h_0, c_0))
        h_1_drop = self.drop(h_1)
        h_tilde, alpha = self.attention_layer(h_1_drop, ctx, ctx_mask)
        logit = self.decoder2action(h_tilde, all_u_t)
        return h_1, c_1, alpha, logit, alpha_v


def batch_action_embeddings(obs):
    """Candidate rows padded to the batch's most: ([B, K, E], padding mask [B, K])."""
    counts = [ob["action_embedding"].size(0) for ob in obs]
    most = max(counts)
    dim = obs[0]["action_embedding"].size(1)
    embedding = torch.zeros(len(obs), most, dim)
    mask = torch.ones(len(obs), most, dtype=torch.bool)
    for i, ob in enumerate(obs):
        embedding[i, :counts[i]] = ob["action_embedding"]
        mask[i, :counts[i]] = False
    return embedding, mask


class FollowerAgent:
    def __init__(self, recipe, world, vocab, args):
        get = lambda k: se.recipe_get(recipe, k)
        se.refuse_unsupported(recipe, "follower.py")
        self.world = world
        self.vocab = vocab
        self.feedback = get("train.feedback")
        self.max_episode_len = int(get("train.max_episode_len"))
        hidden = int(get("model.hidden"))
        dropout = float(get("model.dropout"))
        embedding_dim = world.feature_dim + se.SF_LOC_EMBEDDING_SIZE
        torch.manual_seed(int(args.seed))
        self.encoder = EncoderLSTM(vocab.size, int(get("model.word_embedding")), hidden, dropout,
                                   se.bench_option(recipe, "encoder"))
        attention = se.bench_option(recipe, "attention")
        self.decoder = AttnDecoderLSTM(embedding_dim, hidden, dropout, embedding_dim,
                                       attention == "rewritten")
        self.env = se.SpeakerFollowerEnv(world, int(get("train.batch_size")))
        self.optimizer = se.make_optimizer(recipe, self.parameters())
        self.loop = se.TrainLoop(recipe, world, self.rollout, [self.optimizer],
                                 [self.parameters()], seed=int(args.seed))
        self.options = {"encoder": self.encoder.mode, "attention": attention,
                        "feedback": self.feedback}

    def parameters(self):
        return list(self.encoder.parameters()) + list(self.decoder.parameters())

    def rollout(self, episodes):
        self.encoder.train()
        self.decoder.train()
        batch = len(episodes)
        tokens, lengths = self.vocab.encode_batch([ep["instruction"] for ep in episodes])
        ctx, h_t, c_t = self.encoder(tokens, lengths)
        ctx_mask = torch.arange(tokens.size(1)).unsqueeze(0) >= lengths.unsqueeze(1)
        obs = self.env.reset(episodes)
        u_t_prev = torch.zeros(batch, self.world.feature_dim + se.SF_LOC_EMBEDDING_SIZE)
        loss = 0
        for t in range(self.max_episode_len):
            teacher = [ob["teacher"] for ob in obs]
            if all(a == -1 for a in teacher):
                break
            se.count_decoder_step()
            f_t = torch.stack([self.env.panorama_features(ob) for ob in obs])
            all_u_t, action_mask = batch_action_embeddings(obs)
            h_t, c_t, alpha, logit, alpha_v = self.decoder(u_t_prev, all_u_t, f_t, h_t, c_t,
                                                           ctx, ctx_mask)
            logit = logit.masked_fill(action_mask, -float("inf"))
            target = torch.tensor(teacher, dtype=torch.long)
            loss = loss + F.cross_entropy(logit, target, ignore_index=-1)
            if self.feedback == "teacher":
                a_t = teacher
            else:
                if self.feedback == "sample":
                    picked = torch.multinomial(F.softmax(logit.detach(), 1), 1).squeeze(1)
                else:
                    picked = logit.detach().argmax(1)
                a_t = [-1 if teacher[i] == -1 else int(picked[i]) for i in range(batch)]
            rows = torch.tensor([max(a, 0) for a in a_t], dtype=torch.long)
            u_t_prev = all_u_t[torch.arange(batch), rows]
            obs = self.env.step(a_t, obs)
        return loss

    def step(self):
        return self.loop.step()


def build(recipe, world, vocab, args):
    return FollowerAgent(recipe, world, vocab, args)
