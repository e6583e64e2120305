"""auv_dive_bag: rosbag2 MCAP recording, playback, recovery, controller replay, reports."""
from auv_dive_bag.errors import (BagError, BagExistsError, BagReadError, BagWriteError,
                                 MissingTopicsError, ReplayError, TruncatedBagError)
from auv_dive_bag.reader import Bag, open_bag
from auv_dive_bag.recover import recover
from auv_dive_bag.writer import BagWriter

__all__ = ['Bag', 'BagError', 'BagExistsError', 'BagReadError', 'BagWriteError', 'BagWriter',
           'MissingTopicsError', 'ReplayError', 'TruncatedBagError', 'open_bag', 'recover']
