# The paper's swimmer (§3.1): equal links and masses. Every value is the schema's default:
# rhddp.swimmer.params.SwimmerParams.
