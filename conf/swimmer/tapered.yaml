# A 5-link swimmer with a heavy head and a light tail: one length and mass per link (drag
# and dt: the defaults of rhddp.swimmer.params.SwimmerParams).
n_links: 5
link_length: [1.2, 1.1, 1.0, 0.9, 0.8]
link_mass: [1.5, 1.2, 1.0, 0.8, 0.5]
