"""The path model: a ResNet-18 RGB-D heatmap network, its input normalization, training and the
path extracted from its heatmap."""
