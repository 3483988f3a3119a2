"""Speaker-Follower's speaker (Fried et al. 2018) training step, PyTorch eager, in the
reference's plain style (speaker.py / model.py: the gold route is walked in a Python panoramic
environment to collect each step's panorama and action rows, the route encoder and the word
decoder are LSTMCells stepped in Python). The network and the step are our C++ agent's
(src/models/speaker.cpp, src/agents/speaker_follower/speaker_agent.cpp), module off:

  encoder: at route step t, f~_t = VisualSoftDotAttention(h_{t-1}, 36 panorama rows);
           LSTMCell(dropout([u_t ; f~_t])) (u_t: the taken action's row, zero at STOP); a
           route that ended keeps its state; context = dropout(stack h_t);
           h0 = tanh(Linear(h_last)), c0 = c_last
  decoder: Embedding(vocab, W, padding_idx 0) -> dropout -> LSTMCell(W, H) -> dropout ->
           SoftDotAttention over the route (masked) -> dropout -> Linear(H, vocab)
  step:    teacher forcing from <BOS> on the words + <EOS> (not reversed, <= max_length);
           CE (ignore PAD) averaged over each position's non-PAD targets, summed over
           positions; one Adam over all parameters.

bench.speaker_decoder: "sequence" (bench.style matched, the default: only the LSTM recurrence
stepped, attention, projection and loss over all positions at once, as our C++ teacher_forced
does) or "step" (bench.style reference: the word-by-word decoder call); the same values.
"""

import torch
import torch.nn as nn
import torch.nn.functional as F

import step_env as se
from follower import VisualSoftDotAttention
from seq2seq import SoftDotAttention

ATTENTION_DIM = 256  # SpeakerAgent::kAttentionDim (SF 256)


class SpeakerEncoderLSTM(nn.Module):
    def __init__(self, action_embedding_size, world_embedding_size, hidden_size, dropout_ratio,
                 rewritten=True):
        super().__init__()
        self.hidden_size = hidden_size
        self.drop = nn.Dropout(dropout_ratio)
        self.visual_attention_layer = VisualSoftDotAttention(hidden_size, world_embedding_size,
                                                             ATTENTION_DIM, rewritten)
        self.lstm = nn.LSTMCell(action_embedding_size + world_embedding_size, hidden_size)
        self.encoder2decoder = nn.Linear(hidden_size, hidden_size)

    def forward(self, batched_action_embeddings, world_state_embeddings, active):
        """lists over route steps of [B, E] action rows, [B, 36, E] panoramas, [B] bool."""
        batch = batched_action_embeddings[0].size(0)
        h_t = batched_action_embeddings[0].new_zeros(batch, self.hidden_size)
        c_t = batched_action_embeddings[0].new_zeros(batch, self.hidden_size)
        outputs = []
        for u_t, f_t, on in zip(batched_action_embeddings, world_state_embeddings, active):
            feature, _ = self.visual_attention_layer(h_t, f_t)
            concat_input = torch.cat((u_t, feature), 1)
            drop = self.drop(concat_input)
            h_next, c_next = self.lstm(drop, (h_t, c_t))
            on = on.unsqueeze(1)
            h_t = torch.where(on, h_next, h_t)
            c_t = torch.where(on, c_next, c_t)
            outputs.append(h_next * on)
        ctx = self.drop(torch.stack(outputs, 1))
        decoder_init = torch.tanh(self.encoder2decoder(h_t))
        return ctx, decoder_init, c_t


class SpeakerDecoderLSTM(nn.Module):
    def __init__(self, vocab_size, embedding_size, hidden_size, dropout_ratio):
        super().__init__()
        self.embedding = nn.Embedding(vocab_size, embedding_size, padding_idx=0)
        self.drop = nn.Dropout(dropout_ratio)
        self.lstm = nn.LSTMCell(embedding_size, hidden_size)
        self.attention_layer = SoftDotAttention(hidden_size)
        self.decoder2action = nn.Linear(hidden_size, vocab_size)

    def forward(self, previous_word, h_0, c_0, ctx, ctx_mask):
        word_embeds = self.drop(self.embedding(previous_word))
        h_1, c_1 = self.lstm(word_embeds, (h_0, c_0))
        h_1_drop = self.drop(h_1)
        h_tilde, alpha = self.attention_layer(h_1_drop, ctx, ctx_mask)
        logit = self.decoder2action(self.drop(h_tilde))
        return h_1, c_1, alpha, logit

    def forward_sequence(self, words, h_0, c_0, ctx, ctx_mask):
        """All positions of a teacher-forced sentence: words [B, L] -> logits [B, L, vocab]."""
        embeds = self.drop(self.embedding(words))
        h, c = h_0, c_0
        hs = []
        for x in embeds.unbind(1):
            h, c = self.lstm(x, (h, c))
            hs.append(h)
        queries = self.drop(torch.stack(hs, 1))  # B x L x H
        att = self.attention_layer
        targets = att.linear_in(queries)  # B x L x H
        scores = torch.bmm(targets, ctx.transpose(1, 2)).masked_fill(ctx_mask.unsqueeze(1),
                                                                     -float("inf"))
        weighted = torch.bmm(F.softmax(scores, 2), ctx)
        h_tilde = torch.tanh(att.linear_out(torch.cat((weighted, queries), 2)))
        return self.decoder2action(self.drop(h_tilde))


class SpeakerAgent:
    def __init__(self, recipe, world, vocab, args):
        get = lambda k: se.recipe_get(recipe, k)
        if get("causal.enabled"):
            raise se.InputError("bench/python/speaker.py: causal.enabled is not re-implemented "
                                "(the benchmark uses the module-off recipes)")
        self.world = world
        self.vocab = vocab
        hidden = int(get("model.hidden"))
        dropout = float(get("model.dropout"))
        self.embedding_dim = world.feature_dim + se.SF_LOC_EMBEDDING_SIZE
        self.decoder_mode = se.bench_option(recipe, "speaker_decoder")
        attention = se.bench_option(recipe, "attention")
        torch.manual_seed(int(args.seed))
        self.encoder = SpeakerEncoderLSTM(self.embedding_dim, self.embedding_dim, hidden, dropout,
                                          attention == "rewritten")
        self.decoder = SpeakerDecoderLSTM(vocab.size, int(get("model.word_embedding")), hidden,
                                          dropout)
        self.env = se.SpeakerFollowerEnv(world, int(get("train.batch_size")))
        self.optimizer = se.make_optimizer(recipe, self.parameters())
        self.loop = se.TrainLoop(recipe, world, self.loss, [self.optimizer],
                                 [self.parameters()], seed=int(args.seed))
        self.options = {"speaker_decoder": self.decoder_mode, "attention": attention}

    def parameters(self):
        return list(self.encoder.parameters()) + list(self.decoder.parameters())

    def read_routes(self, episodes):
        """Walks each gold route: per step, the panorama rows [B, 36, E], the taken action's
        row [B, E] (zero at STOP and past the end) and which routes are still on."""
        obs = self.env.reset(episodes)
        longest = max(len(ep["path"]) for ep in episodes)
        zero_panorama = torch.zeros(se.VIEW_COUNT, self.embedding_dim)
        zero_action = torch.zeros(self.embedding_dim)
        panoramas, actions, active = [], [], []
        for t in range(longest):
            f_t, u_t, on, chosen = [], [], [], []
            for i, ep in enumerate(episodes):
                path = ep["path"]
                if t >= len(path):
                    f_t.append(zero_panorama)
                    u_t.append(zero_action)
                    on.append(False)
                    chosen.append(-1)
                    continue
                ob = obs[i]
                f_t.append(self.env.panorama_features(ob))
                action = 0  # STOP at the route's end
                if t + 1 < len(path):
                    action = next((k + 1 for k, c in enumerate(ob["candidates"])
                                   if c["viewpointId"] == path[t + 1]), -1)
                    if action < 0:
                        raise se.InputError("%s: %s is not a candidate from %s"
                                            % (ep["instr_id"], path[t + 1], ob["viewpoint"]))
                u_t.append(ob["action_embedding"][action])
                on.append(True)
                chosen.append(action)
            panoramas.append(torch.stack(f_t))
            actions.append(torch.stack(u_t))
            active.append(torch.tensor(on))
            obs = self.env.step(chosen, obs)
        return actions, panoramas, active

    def loss(self, episodes):
        self.encoder.train()
        self.decoder.train()
        batch = len(episodes)
        actions, panoramas, active = self.read_routes(episodes)
        ctx, h_t, c_t = self.encoder(actions, panoramas, active)
        ctx_mask = ~torch.stack(active, 1)
        targets, _ = self.vocab.encode_batch([ep["instruction"] for ep in episodes], "speaker")
        words = torch.cat([torch.full((batch, 1), self.vocab.bos, dtype=torch.long),
                           targets[:, :-1]], 1)
        if self.decoder_mode == "sequence":
            logits = self.decoder.forward_sequence(words, h_t, c_t, ctx, ctx_mask)
            # The same sum of per-position means, without L slices of the [B, L, vocab] logits
            # (each slice's backward would fill a whole-size gradient).
            nll = F.cross_entropy(logits.transpose(1, 2), targets, ignore_index=0,
                                  reduction="none")  # B x L
            return (nll.sum(0) / targets.ne(0).sum(0).clamp_min(1)).sum()
        loss = 0
        for t in range(targets.size(1)):
            h_t, c_t, alpha, logit = self.decoder(words[:, t], h_t, c_t, ctx, ctx_mask)
            loss = loss + F.cross_entropy(logit, targets[:, t], ignore_index=0)
        return loss

    def step(self):
        return self.loop.step()


def build(recipe, world, vocab, args):
    return SpeakerAgent(recipe, world, vocab, args)
