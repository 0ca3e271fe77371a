//! Graph IR and the DAFStereoNets zoo (work in progress: see issue 3).
