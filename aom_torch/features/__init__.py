"""Image features of Alg. 4.1 as batched tensor ops (CPU or CUDA): LAB, MR8 textons, HOG,
k-means codebooks, nearest-centre quantisation and 7-region histograms."""

from aom_torch.features.colour import LabPixels, lab_image, lab_pixels
from aom_torch.features.extractor import AttributeFeatures, FeatureSettings, FrameSamples, frame_samples
from aom_torch.features.histograms import NUM_REGIONS, region_histograms
from aom_torch.features.hog import HOG, hog_blocks, hog_cells, hog_pyramid
from aom_torch.features.kmeans import KMeansResult, kmeans
from aom_torch.features.quantize import Codebook, nearest_centre
from aom_torch.features.texton import MR8FilterBank, mr8_responses, texton_responses

__all__ = ["AttributeFeatures", "Codebook", "FeatureSettings", "FrameSamples", "HOG", "KMeansResult", "LabPixels",
           "MR8FilterBank", "NUM_REGIONS", "frame_samples", "hog_blocks", "hog_cells", "hog_pyramid", "kmeans",
           "lab_image", "lab_pixels", "mr8_responses", "nearest_centre", "region_histograms", "texton_responses"]
