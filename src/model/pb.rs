//! The PB update: weights frozen, only `p` moves, by momentum SGD.
