//! Formation control (§3.6, §4.2.2; Fig 4.2's "formation controller" block): the desired geometry
//! and graphs ([`formation::FormationSpec`]) and the baseline range–bearing laws (Eqs 4.9–4.13).

pub mod formation;
