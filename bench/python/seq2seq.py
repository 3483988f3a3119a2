"""R2R Seq2Seq (Anderson et al. 2018) training step, PyTorch eager, in the reference's plain
style (nn.LSTM over the packed reversed instruction, an LSTMCell decoder stepped in a Python loop
over a Python environment). The network and the step are our C++ agent's
(src/models/seq2seq.cpp, src/agents/seq2seq/seq2seq_agent.cpp) with the module off:

  encoder: Embedding(vocab, W, padding_idx 0) -> dropout -> LSTM(W, H) (packed) ->
           context = dropout(outputs), h0 = tanh(Linear(H, H)(h_last)), c0 = c_last
  decoder: [Embedding(8, A)(a_{t-1}) ; f_t] -> dropout -> LSTMCell(A + D, H) -> dropout ->
           SoftDotAttention(H) (no biases, masked softmax) -> Linear(H, 6)
  step:    CE(ignore <ignore>) of each step summed over <= max_episode_len steps, forward
           masked where the view has no navigable location, teacher/sample/argmax feedback,
           one Adam over all parameters (lr, weight decay from the recipe).
"""

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

import step_env as se


class EncoderLSTM(nn.Module):
    """mode "packed" (bench.style reference): the references' nn.LSTM over
    pack_padded_sequence; its CPU backward in torch 1.13 is slow (per-step narrow() gradients
    of the whole packed input). mode "cell" (bench.style matched): the same LSTM as an
    nn.LSTMCell stepped over the padded batch, each row's state frozen after its last token
    (what our C++ encoder does; the same losses and parameter count)."""

    def __init__(self, vocab_size, embedding_size, hidden_size, dropout_ratio, mode="cell"):
        super().__init__()
        self.mode = mode
        self.hidden_size = hidden_size
        self.embedding = nn.Embedding(vocab_size, embedding_size, padding_idx=0)
        self.drop = nn.Dropout(dropout_ratio)
        if mode == "packed":
            self.lstm = nn.LSTM(embedding_size, hidden_size, 1, batch_first=True)
        else:
            self.lstm = nn.LSTMCell(embedding_size, hidden_size)
        self.encoder2decoder = nn.Linear(hidden_size, hidden_size)

    def forward(self, tokens, lengths):
        embeds = self.drop(self.embedding(tokens))
        if self.mode == "packed":
            packed = pack_padded_sequence(embeds, lengths, batch_first=True,
                                          enforce_sorted=False)
            enc_h, (h_t, c_t) = self.lstm(packed)
            ctx, _ = pad_packed_sequence(enc_h, batch_first=True, total_length=tokens.size(1))
            h_t, c_t = h_t[-1], c_t[-1]
        else:
            batch = tokens.size(0)
            h_t = embeds.new_zeros(batch, self.hidden_size)
            c_t = embeds.new_zeros(batch, self.hidden_size)
            outputs = []
            for t, x in enumerate(embeds.unbind(1)):
                h_next, c_next = self.lstm(x, (h_t, c_t))
                active = (lengths > t).unsqueeze(1)
                h_t = torch.where(active, h_next, h_t)
                c_t = torch.where(active, c_next, c_t)
                outputs.append(h_next * active)
            ctx = torch.stack(outputs, 1)
        h0 = torch.tanh(self.encoder2decoder(h_t))
        return self.drop(ctx), h0, c_t


class SoftDotAttention(nn.Module):
    """Luong "general" attention: score = ctx . (W_in h); h~ = tanh(W_out [weighted ; h])."""

    def __init__(self, dim):
        super().__init__()
        self.linear_in = nn.Linear(dim, dim, bias=False)
        self.linear_out = nn.Linear(dim * 2, dim, bias=False)

    def forward(self, h, context, mask=None):
        target = self.linear_in(h).unsqueeze(2)  # B x D x 1
        attn = torch.bmm(context, target).squeeze(2)  # B x L
        if mask is not None:
            attn = attn.masked_fill(mask, -float("inf"))
        attn = F.softmax(attn, dim=1)
        weighted = torch.bmm(attn.unsqueeze(1), context).squeeze(1)  # B x D
        h_tilde = torch.tanh(self.linear_out(torch.cat((weighted, h), 1)))
        return h_tilde, attn


class AttnDecoderLSTM(nn.Module):
    def __init__(self, input_action_size, output_action_size, embedding_size, hidden_size,
                 dropout_ratio, feature_size):
        super().__init__()
        self.embedding = nn.Embedding(input_action_size, embedding_size)
        self.drop = nn.Dropout(dropout_ratio)
        self.lstm = nn.LSTMCell(embedding_size + feature_size, hidden_size)
        self.attention_layer = SoftDotAttention(hidden_size)
        self.decoder2action = nn.Linear(hidden_size, output_action_size)

    def forward(self, action, feature, h_0, c_0, ctx, ctx_mask):
        action_embeds = self.embedding(action)
        concat_input = torch.cat((action_embeds, feature), 1)
        drop = self.drop(concat_input)
        h_1, c_1 = self.lstm(drop, (h_0, c_0))
        h_1_drop = self.drop(h_1)
        h_tilde, alpha = self.attention_layer(h_1_drop, ctx, ctx_mask)
        logit = self.decoder2action(h_tilde)
        return h_1, c_1, alpha, logit


class Seq2SeqAgent:
    def __init__(self, recipe, world, vocab, args):
        get = lambda k: se.recipe_get(recipe, k)
        se.refuse_unsupported(recipe, "seq2seq.py")
        self.world = world
        self.vocab = vocab
        self.feedback = get("train.feedback")
        self.max_episode_len = int(get("train.max_episode_len"))
        batch_size = int(get("train.batch_size"))
        hidden = int(get("model.hidden"))
        dropout = float(get("model.dropout"))
        torch.manual_seed(int(args.seed))
        self.encoder = EncoderLSTM(vocab.size, int(get("model.word_embedding")), hidden, dropout,
                                   se.bench_option(recipe, "encoder"))
        self.decoder = AttnDecoderLSTM(se.IGNORE + 1, se.END + 1,
                                       int(get("model.action_embedding")), hidden, dropout,
                                       world.feature_dim)
        self.env = se.LowLevelEnv(world, batch_size)
        self.optimizer = se.make_optimizer(recipe, self.parameters())
        self.loop = se.TrainLoop(recipe, world, self.rollout, [self.optimizer],
                                 [self.parameters()], seed=int(args.seed))
        self.options = {"encoder": self.encoder.mode, "feedback": self.feedback}

    def parameters(self):
        return list(self.encoder.parameters()) + list(self.decoder.parameters())

    def _feature_variable(self, obs):
        return torch.stack([ob["feature"] for ob in obs])

    def _teacher_action(self, obs, ended):
        return torch.tensor([se.IGNORE if ended[i] else ob["teacher"]
                             for i, ob in enumerate(obs)], dtype=torch.long)

    def rollout(self, episodes):
        self.encoder.train()
        self.decoder.train()
        batch = len(episodes)
        tokens, lengths = self.vocab.encode_batch([ep["instruction"] for ep in episodes])
        ctx, h_t, c_t = self.encoder(tokens, lengths)
        ctx_mask = torch.arange(tokens.size(1)).unsqueeze(0) >= lengths.unsqueeze(1)
        obs = self.env.reset(episodes)
        a_t = torch.full((batch,), se.START, dtype=torch.long)
        ended = [False] * batch
        loss = 0
        for t in range(self.max_episode_len):
            se.count_decoder_step()
            f_t = self._feature_variable(obs)
            h_t, c_t, alpha, logit = self.decoder(a_t, f_t, h_t, c_t, ctx, ctx_mask)
            # Forward is impossible where the view shows no navigable location.
            blocked = torch.tensor([ob["navigable_count"] <= 1 for ob in obs])
            forward_column = torch.zeros_like(logit, dtype=torch.bool)
            forward_column[:, se.FORWARD] = blocked
            logit = logit.masked_fill(forward_column, -float("inf"))
            target = self._teacher_action(obs, ended)
            loss = loss + F.cross_entropy(logit, target, ignore_index=se.IGNORE)
            if self.feedback == "teacher":
                a_t = target
            elif self.feedback == "sample":
                a_t = torch.multinomial(F.softmax(logit.detach(), 1), 1).squeeze(1)
            else:
                a_t = logit.detach().argmax(1)
            env_actions = []
            next_inputs = []
            for i in range(batch):
                a = int(a_t[i])
                if ended[i]:
                    env_actions.append(-1)
                    next_inputs.append(se.IGNORE)
                    continue
                next_inputs.append(a)
                if a == se.END:
                    ended[i] = True
                    env_actions.append(-1)
                else:
                    env_actions.append(a)
            a_t = torch.tensor(next_inputs, dtype=torch.long)
            obs = self.env.step(env_actions)
            if all(ended):
                break
        return loss

    def step(self):
        return self.loop.step()


def build(recipe, world, vocab, args):
    return Seq2SeqAgent(recipe, world, vocab, args)
