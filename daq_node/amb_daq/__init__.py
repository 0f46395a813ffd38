"""amb_daq"""
